"""Highway: two carriageways of `lanes` lanes each, split by a median, with one on-ramp and one
off-ramp per direction.

Each carriageway is a chain of one-way roads (lane 0 next to the median, lane n-1 at the kerb):
  plain -> merge (n + 1 lanes) -> plain -> plain -> ...
The on-ramp (1 lane) flows into the merge segment's extra kerb lane, an acceleration lane with
no successor: traffic must change left into lane n-1 before it ends. At the diverge the kerb
lane of the segment before has two successors: the next segment's kerb lane and the off-ramp,
which tapers away to the right. Ramps start and end at dead ends (traffic spawns / despawns).
The eastbound carriageway (+x) lies on the +y side of the reference line (traffic keeps right);
the westbound one is its mirror, so each interchange pairs one direction's on-ramp with the
other's off-ramp.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from sim.geometry import headings, lateral, offset
from sim.map import Map, PropKind
from sim.map_builder import MapBuilder, RoadHandle
from sim.maps import check_range, register_map
from sim.maps.common import KMH, along, clear_props, sine_centerline

LANE_M = 3.5
RAMP_SPEED_KMH = 60.0
MERGE_M = 220.0  # acceleration lane length (m)
RAMP_M = 250.0  # ramp length (m)
RAMP_OFFSET_M = 45.0  # how far the ramp's far end lies from the kerb lane (m)
LATERAL_G = 0.08


@dataclass(frozen=True)
class HighwayParams:
    """lanes: lanes per direction (3..5); speed_kmh: mainline limit (90..120); length_m: total
    length (1000..5000 m); median_m: gap between the carriageways (1..12 m); curviness: 0
    straight .. 1 curves down to the design radius."""

    lanes: int = 3
    speed_kmh: float = 100.0
    length_m: float = 2000.0
    median_m: float = 4.0
    curviness: float = 0.5

    def __post_init__(self):
        check_range("highway", "lanes", self.lanes, 3, 5)
        check_range("highway", "speed_kmh", self.speed_kmh, 90.0, 120.0)
        check_range("highway", "length_m", self.length_m, 1000.0, 5000.0)
        check_range("highway", "median_m", self.median_m, 1.0, 12.0)
        check_range("highway", "curviness", self.curviness, 0.0, 1.0)


@register_map("highway", HighwayParams)
def build_highway(seed: int, p: HighwayParams) -> Map:
    b = MapBuilder("highway", seed, p.__dict__)
    rng = b.rng
    v = p.speed_kmh * KMH
    ref = sine_centerline(rng, p.length_m, v**2 / (9.81 * LATERAL_G), p.curviness)
    for name, cl in (("east", offset(ref, p.median_m / 2)),
                     ("west", offset(ref[::-1], p.median_m / 2))):
        _carriageway(b, name, cl, p.lanes, v)
    _verges(b, rng, ref, p)
    clear_props(b, margin_m=1.0)
    return b.finish()


def _carriageway(b: MapBuilder, name: str, cl: np.ndarray, n: int, v: float) -> None:
    """One direction along `cl` (K, 2) (1 m spacing; its lanes lie to its right)."""
    total = len(cl) - 1
    i_on = int(max(0.25 * total, RAMP_M + 10))
    i_merge_end = i_on + int(MERGE_M)
    i_off = int(min(0.7 * total, total - RAMP_M - 10))
    cuts = [0, i_on, i_merge_end, i_off, total]
    segs: list[RoadHandle] = []
    for k in range(len(cuts) - 1):
        lanes = n + 1 if k == 1 else n
        segs.append(b.add_road(cl[cuts[k]: cuts[k + 1] + 1], lanes, 0, v, lane_width=LANE_M,
                               sidewalks=False, name=f"{name}{k}"))
    for a, c in itertools.pairwise(segs):
        for la, lc in zip(a.fwd[:n], c.fwd[:n], strict=True):
            b.link(la, lc)
        # share the graph node so highway-env's RoadNetwork sees the chain as connected
        for lc in c.fwd:
            b.lanes[lc].node_from = b.lanes[a.fwd[0]].node_to
    v_ramp = RAMP_SPEED_KMH * KMH
    d_kerb = (n - 0.5) * LANE_M
    # on-ramp: arrives tangentially at the start of the acceleration lane (kerb lane n)
    accel = segs[1].fwd[n]
    u = np.linspace(0.0, 1.0, int(RAMP_M) + 1)
    s = cuts[1] - RAMP_M * (1.0 - u)
    line = along(cl, s, d_kerb + LANE_M + RAMP_OFFSET_M * (1.0 - u) ** 2)
    ramp_on = _ramp(b, line, v_ramp, f"ramp_on_{name}")
    b.lanes[ramp_on].polyline[-1] = b.lanes[accel].polyline[0]
    b.lanes[ramp_on].node_to = b.lanes[accel].node_from
    b.link(ramp_on, accel)
    # off-ramp: leaves the end of the kerb lane of the segment before the diverge
    kerb = segs[2].fwd[n - 1]
    s = cuts[3] + RAMP_M * u
    line = along(cl, s, d_kerb + RAMP_OFFSET_M * u**2)
    ramp_off = _ramp(b, line, v_ramp, f"ramp_off_{name}")
    b.lanes[ramp_off].polyline[0] = b.lanes[kerb].polyline[-1]
    b.lanes[ramp_off].node_from = b.lanes[kerb].node_to
    b.link(kerb, ramp_off)


def _ramp(b: MapBuilder, lane_line: np.ndarray, v: float, name: str) -> int:
    """A one-lane one-way road whose lane centre follows `lane_line` (K, 2) m; returns the lane
    id (the caller snaps the end that touches the carriageway onto it exactly)."""
    road = b.add_road(offset(lane_line, -LANE_M / 2), 1, 0, v, lane_width=LANE_M,
                      sidewalks=False, name=name)
    return road.fwd[0]


def _verges(b: MapBuilder, rng: np.random.Generator, ref: np.ndarray, p: HighwayParams) -> None:
    """Lamp posts in the median, poles and trees on both verges."""
    h = headings(ref)
    lat = lateral(h)
    edge = p.median_m / 2 + p.lanes * LANE_M  # from the reference line to each kerb (m)
    for i in range(20, len(ref) - 20, 60):
        b.add_prop(PropKind.POLE, ref[i], (0.3, 0.3, 10.0), float(h[i]))
        for sign in (1.0, -1.0):
            b.add_prop(PropKind.POLE, ref[i] + sign * (edge + 4.0) * lat[i], (0.3, 0.3, 8.0),
                       float(h[i]))
    for _ in range(int(len(ref) / 12)):
        i = int(rng.integers(0, len(ref)))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        xy = ref[i] + sign * (edge + rng.uniform(8.0, 40.0)) * lat[i]
        b.add_prop(PropKind.TREE, xy, (3.0, 3.0, float(rng.uniform(6.0, 15.0))))
