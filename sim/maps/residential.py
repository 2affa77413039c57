"""Residential area: a small irregular grid of two-way single-lane 30 km/h streets.

Row and column spacings vary around `block_m` and every node is jittered, so streets meet at
slightly skewed angles. Inner 4-way junctions are all-way stops, edge T junctions (and inner
ones where a street is left out) are priority junctions with the stop sign on the stem, the
corners are bends. Most streets have parking lanes with parked cars; blocks hold detached
houses set back behind front yards, and trees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import wrap_angle
from sim.map import Map, PropKind
from sim.map_builder import SIDEWALK_M, MapBuilder, RoadHandle
from sim.maps import check_range, register_map
from sim.maps.common import KMH, clear_props
from sim.types import JunctionControl

SPEED_MPS = 30 * KMH
LANE_M = 3.25
PARKING_M = 2.5


@dataclass(frozen=True)
class ResidentialParams:
    """blocks_x (3..5) / blocks_y (2..4): blocks per axis; block_m: mean block size (50..120 m);
    block_jitter: relative spread of row / column spacings (0..0.3); node_jitter_m: random
    shift of each node (0..6 m); parking_share: share of street sides with a parking lane
    (0..1); missing_streets: inner streets left out, making inner T junctions (0..3);
    parked_share: share of parking slots taken (0..1)."""

    blocks_x: int = 3
    blocks_y: int = 2
    block_m: float = 80.0
    block_jitter: float = 0.2
    node_jitter_m: float = 3.0
    parking_share: float = 0.75
    missing_streets: int = 1
    parked_share: float = 0.5

    def __post_init__(self):
        check_range("residential", "blocks_x", self.blocks_x, 3, 5)
        check_range("residential", "blocks_y", self.blocks_y, 2, 4)
        check_range("residential", "block_m", self.block_m, 50.0, 120.0)
        check_range("residential", "block_jitter", self.block_jitter, 0.0, 0.3)
        check_range("residential", "node_jitter_m", self.node_jitter_m, 0.0, 6.0)
        check_range("residential", "parking_share", self.parking_share, 0.0, 1.0)
        check_range("residential", "missing_streets", self.missing_streets, 0, 3)
        check_range("residential", "parked_share", self.parked_share, 0.0, 1.0)


@register_map("residential", ResidentialParams)
def build_residential(seed: int, p: ResidentialParams) -> Map:
    b = MapBuilder("residential", seed, p.__dict__)
    rng = b.rng
    nx, ny = p.blocks_x + 1, p.blocks_y + 1
    xs = _spacings(rng, p.blocks_x, p.block_m, p.block_jitter)
    ys = _spacings(rng, p.blocks_y, p.block_m, p.block_jitter)
    node = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1)
    node = node + rng.uniform(-p.node_jitter_m, p.node_jitter_m, node.shape)

    # streets as node pairs; a few inner ones left out (both ends must stay 4-way before, and
    # at least two 4-way junctions must remain)
    edges = [((i, j), (i + 1, j)) for j in range(ny) for i in range(nx - 1)]
    edges += [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    degree: dict[tuple[int, int], int] = {}
    for u, v in edges:
        degree[u] = degree.get(u, 0) + 1
        degree[v] = degree.get(v, 0) + 1
    for _ in range(p.missing_streets):
        cand = [k for k, (u, v) in enumerate(edges) if degree[u] == degree[v] == 4]
        four_way = sum(d == 4 for d in degree.values())
        if not cand or four_way - 2 < 2:
            break
        u, v = edges.pop(cand[int(rng.integers(len(cand)))])
        degree[u] -= 1
        degree[v] -= 1

    # parking per street side (fwd, bwd); half widths per side
    parking = {e: (bool(rng.random() < p.parking_share), bool(rng.random() < p.parking_share))
               for e in edges}

    def half(e) -> float:
        return LANE_M + PARKING_M * max(parking[e])

    horizontal = {e: e[0][1] == e[1][1] for e in edges}
    ext: dict[tuple[tuple[int, int], bool], float] = {}  # (node, road is horizontal) -> m
    for e in edges:
        for n in e:
            key = (n, not horizontal[e])  # roads of the other axis must clear this one
            ext[key] = max(ext.get(key, 0.0), half(e) + 1.0)
    arms: dict[tuple[int, int], list[tuple[RoadHandle, str]]] = {}
    for e in edges:
        u, v = e
        pu, pv = node[u], node[v]
        d = (pv - pu) / np.linalg.norm(pv - pu)
        a = pu + d * ext.get((u, horizontal[e]), 1.0)
        c = pv - d * ext.get((v, horizontal[e]), 1.0)
        r = b.add_road(np.stack([a, c]), 1, 1, SPEED_MPS, lane_width=LANE_M,
                       parking=parking[e], name=f"street{u[0]}{u[1]}_{v[0]}{v[1]}")
        arms.setdefault(u, []).append((r, "a"))
        arms.setdefault(v, []).append((r, "b"))

    for _n, road_ends in sorted(arms.items()):
        if len(road_ends) == 4:
            b.add_junction(road_ends, JunctionControl.ALL_WAY_STOP)
        elif len(road_ends) == 3:
            b.add_junction(road_ends, JunctionControl.PRIORITY, major=_through_pair(road_ends))
        else:
            b.add_junction(road_ends, JunctionControl.UNCONTROLLED, crosswalks=False)

    for r in b.handles:
        b.street_furniture(r, spacing_m=24.0, parked_share=p.parked_share)
    for i in range(nx - 1):
        for j in range(ny - 1):
            margin = LANE_M + PARKING_M + SIDEWALK_M + 2.0
            lo = np.array([max(node[i, j, 0], node[i, j + 1, 0]),
                           max(node[i, j, 1], node[i + 1, j, 1])]) + margin
            hi = np.array([min(node[i + 1, j, 0], node[i + 1, j + 1, 0]),
                           min(node[i, j + 1, 1], node[i + 1, j + 1, 1])]) - margin
            _houses(b, lo, hi)
    clear_props(b, margin_m=0.5)
    return b.finish()


def _spacings(rng: np.random.Generator, n: int, mean_m: float, jitter: float) -> np.ndarray:
    """Node coordinates (n + 1,) m along one axis: cumulative block sizes around `mean_m`."""
    sizes = mean_m * (1.0 + jitter * rng.uniform(-1.0, 1.0, n))
    return np.concatenate([[0.0], np.cumsum(np.maximum(sizes, 45.0))])


def _through_pair(road_ends: list[tuple[RoadHandle, str]]) -> tuple[int, int]:
    """The two arms of a T junction that are most nearly opposite: the through (major) road."""
    hs = []
    for road, end in road_ends:
        cl = road.centerline
        d = cl[-1] - cl[-2] if end == "b" else cl[0] - cl[1]
        hs.append(np.arctan2(d[1], d[0]))
    best, pair = -1.0, (0, 1)
    for x in range(len(hs)):
        for y in range(x + 1, len(hs)):
            gap = abs(float(wrap_angle(hs[x] - hs[y])))
            if gap > best:
                best, pair = gap, (x, y)
    return pair


def _houses(b: MapBuilder, lo: np.ndarray, hi: np.ndarray) -> None:
    """Detached houses behind front yards along each side of the block rectangle lo..hi (2,) m,
    trees in the yards between and behind them."""
    rng = b.rng
    size = hi - lo
    if np.any(size < 14.0):
        return
    deep = 16.0  # setback + house depth, at most (m)
    boxes: list[tuple[np.ndarray, np.ndarray]] = []  # axis-aligned (lo, hi) of each house
    for axis in (0, 1):
        other = 1 - axis
        sides = [0, 1] if size[other] >= 2 * deep + 2 else [0]
        start, stop = lo[axis], hi[axis]
        if axis == 1:  # the column rows sit between the corner houses of the x rows
            start, stop = lo[1] + deep + 2.0, hi[1] - deep - 2.0
            if size[0] < 2 * deep + 2:
                continue
        for side in sides:
            x = start + rng.uniform(0.0, 4.0)
            while True:
                w = rng.uniform(8.0, 13.0)
                if x + w > stop:
                    break
                depth = rng.uniform(8.0, 11.0)
                setback = rng.uniform(2.0, deep - depth)
                c = np.zeros(2)
                c[axis] = x + w / 2
                c[other] = (lo[other] + setback + depth / 2 if side == 0
                            else hi[other] - setback - depth / 2)
                ext = np.zeros(2)
                ext[axis], ext[other] = w / 2, depth / 2
                boxes.append((c - ext, c + ext))
                length, width = (w, depth) if axis == 0 else (depth, w)
                b.add_prop(PropKind.BUILDING, c, (length, width, rng.uniform(5.0, 9.0)))
                x += w + rng.uniform(4.0, 9.0)
    # trees: a few per 400 m^2 of block, kept out of the houses
    n_trees = int(size[0] * size[1] / 400.0)
    for _ in range(n_trees):
        xy = lo + rng.uniform(0.0, 1.0, 2) * size
        if all(np.any(xy < blo - 1.5) or np.any(xy > bhi + 1.5) for blo, bhi in boxes):
            b.add_prop(PropKind.TREE, xy, (2.0, 2.0, rng.uniform(5.0, 10.0)))
