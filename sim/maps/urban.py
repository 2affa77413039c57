"""Urban grid: blocks_x x blocks_y blocks, avenues with two lanes per direction, streets with one,
signalized and all-way-stop 4-way junctions inside, priority T junctions (stop sign on the stem)
on the edges, bends at the corners, parking lanes, bike lanes, buildings, poles and trees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.map import Map
from sim.map_builder import SIDEWALK_M, MapBuilder, RoadHandle
from sim.maps import check_range, register_map
from sim.types import JunctionControl

KMH = 1 / 3.6


@dataclass(frozen=True)
class UrbanParams:
    """blocks_x / blocks_y: blocks per axis (3..8); block_m: node spacing (60..200 m);
    signal_share: share of inner 4-way junctions with lights (the rest are all-way stops; at
    least one of each when there are two or more inner junctions)."""

    blocks_x: int = 3
    blocks_y: int = 3
    block_m: float = 110.0
    signal_share: float = 0.7
    green_s: float = 12.0
    yellow_s: float = 3.0
    all_red_s: float = 1.5

    def __post_init__(self):
        check_range("urban", "blocks_x", self.blocks_x, 3, 8)
        check_range("urban", "blocks_y", self.blocks_y, 3, 8)
        check_range("urban", "block_m", self.block_m, 60.0, 200.0)
        check_range("urban", "signal_share", self.signal_share, 0.0, 1.0)
        check_range("urban", "green_s", self.green_s, 3.0, 120.0)
        check_range("urban", "yellow_s", self.yellow_s, 1.0, 10.0)
        check_range("urban", "all_red_s", self.all_red_s, 0.0, 10.0)


@register_map("urban", UrbanParams)
def build_urban(seed: int, p: UrbanParams) -> Map:
    b = MapBuilder("urban", seed, p.__dict__)
    rng = b.rng
    nx, ny = p.blocks_x + 1, p.blocks_y + 1
    avenue_row = int(rng.integers(1, ny - 1))
    avenue_col = int(rng.integers(1, nx - 1))
    # per row / column: (lanes per direction, bike lanes, parking lanes, speed m/s)
    rows = [_street(rng, j == avenue_row) for j in range(ny)]
    cols = [_street(rng, i == avenue_col) for i in range(nx)]
    node = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1) * p.block_m

    def half(spec) -> float:
        n, bike, park, _ = spec
        return n * 3.5 + 1.5 * bike + 2.5 * park

    # junction boxes reach 4 m past the crossing road's kerbs: turns of about 6-12 m radius
    ext_x = np.array([[half(cols[i]) + 4.0 for j in range(ny)] for i in range(nx)])
    ext_y = np.array([[half(rows[j]) + 4.0 for j in range(ny)] for i in range(nx)])
    arms: dict[tuple[int, int], list[tuple[RoadHandle, str]]] = {}
    handles_x: dict[tuple[int, int], RoadHandle] = {}
    handles_y: dict[tuple[int, int], RoadHandle] = {}
    for j in range(ny):
        n, bike, park, v = rows[j]
        for i in range(nx - 1):
            a = node[i, j] + [ext_x[i, j], 0.0]
            c = node[i + 1, j] - [ext_x[i + 1, j], 0.0]
            r = b.add_road(np.stack([a, c]), n, n, v, bike=(bike, bike), parking=(park, park),
                           name=f"row{j}_{i}")
            handles_x[i, j] = r
            arms.setdefault((i, j), []).append((r, "a"))
            arms.setdefault((i + 1, j), []).append((r, "b"))
    for i in range(nx):
        n, bike, park, v = cols[i]
        for j in range(ny - 1):
            a = node[i, j] + [0.0, ext_y[i, j]]
            c = node[i, j + 1] - [0.0, ext_y[i, j + 1]]
            r = b.add_road(np.stack([a, c]), n, n, v, bike=(bike, bike), parking=(park, park),
                           name=f"col{i}_{j}")
            handles_y[i, j] = r
            arms.setdefault((i, j), []).append((r, "a"))
            arms.setdefault((i, j + 1), []).append((r, "b"))
    inner = [(i, j) for i in range(1, nx - 1) for j in range(1, ny - 1)]
    n_sig = round(p.signal_share * len(inner))
    if len(inner) >= 2:
        n_sig = min(max(n_sig, 1), len(inner) - 1)
    signalized = {inner[k] for k in rng.permutation(len(inner))[:n_sig]}
    timing = (p.green_s, p.yellow_s, p.all_red_s)
    for (i, j), road_ends in sorted(arms.items()):
        if len(road_ends) == 4:
            control = (JunctionControl.SIGNALIZED if (i, j) in signalized
                       else JunctionControl.ALL_WAY_STOP)
            b.add_junction(road_ends, control, timing=timing)
        elif len(road_ends) == 3:
            # the stem of the T is the arm pointing inwards; the through road has priority
            horizontal_edge = j in (0, ny - 1)
            major = tuple(k for k, (r, _e) in enumerate(road_ends)
                          if (r.id in {h.id for h in handles_x.values()}) == horizontal_edge)
            b.add_junction(road_ends, JunctionControl.PRIORITY, major=major)
        else:
            b.add_junction(road_ends, JunctionControl.UNCONTROLLED, crosswalks=False)
    for r in b.handles:
        b.street_furniture(r)
    for i in range(nx - 1):
        for j in range(ny - 1):
            lo = node[i, j] + [half(cols[i]) + SIDEWALK_M + 2, half(rows[j]) + SIDEWALK_M + 2]
            hi = node[i + 1, j + 1] - [half(cols[i + 1]) + SIDEWALK_M + 2,
                                       half(rows[j + 1]) + SIDEWALK_M + 2]
            b.buildings_in(lo, hi)
    return b.finish()


def _street(rng: np.random.Generator, avenue: bool) -> tuple[int, bool, bool, float]:
    if avenue:
        return 2, bool(rng.random() < 0.5), False, 50 * KMH
    bike = bool(rng.random() < 0.35)
    park = bool(rng.random() < 0.5)
    return 1, bike, park, float(rng.choice([30, 40, 50])) * KMH
