"""Rural road: a long, gently curving two-way road (one lane per direction) with side roads.

The main road runs roughly along +x. Every `junction_spacing_m` (jittered) a side road leaves it
at a priority T junction, alternating sides: the main road has right of way, the side road's
stem has a stop sign. The main road is split into segments that meet at each junction. Side
roads run a few hundred metres away from the main road, bending gently, and end at dead ends
(traffic despawns there), as do both ends of the main road. No sidewalks or crosswalks; utility
poles along the main road, tree clusters and a few farm buildings in the fields.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import headings, lateral
from sim.map import Map, PropKind
from sim.map_builder import MapBuilder
from sim.maps import check_range, register_map
from sim.maps.common import KMH, clear_props, heading_profile_line, sine_centerline
from sim.types import JunctionControl

MAIN_LANE_M = 3.5
SIDE_LANE_M = 3.25
LATERAL_G = 0.15  # design lateral acceleration for the minimum curve radius (g)


@dataclass(frozen=True)
class RuralParams:
    """length_m: main road length (1500..5000 m, along x); speed_kmh: main road limit (50..90);
    junction_spacing_m: mean distance between side roads (250..1000 m); side_road_m: side road
    length (100..600 m); curviness: 0 straight .. 1 curves down to the design radius for the
    speed limit."""

    length_m: float = 2500.0
    speed_kmh: float = 80.0
    junction_spacing_m: float = 500.0
    side_road_m: float = 300.0
    curviness: float = 0.8

    def __post_init__(self):
        check_range("rural", "length_m", self.length_m, 1500.0, 5000.0)
        check_range("rural", "speed_kmh", self.speed_kmh, 50.0, 90.0)
        check_range("rural", "junction_spacing_m", self.junction_spacing_m, 250.0, 1000.0)
        check_range("rural", "side_road_m", self.side_road_m, 100.0, 600.0)
        check_range("rural", "curviness", self.curviness, 0.0, 1.0)


@register_map("rural", RuralParams)
def build_rural(seed: int, p: RuralParams) -> Map:
    b = MapBuilder("rural", seed, p.__dict__)
    rng = b.rng
    v = p.speed_kmh * KMH
    v_side = min(60.0, p.speed_kmh) * KMH
    min_radius = v**2 / (9.81 * LATERAL_G)
    ref = sine_centerline(rng, p.length_m, min_radius, p.curviness)
    h_ref = headings(ref)
    n = len(ref)

    # junction sites (indices into ref, 1 m apart), alternating sides (+1 right of +x travel)
    sites = []
    s = p.junction_spacing_m * rng.uniform(0.6, 1.0)
    while s < n - 200.0:
        sites.append(int(s))
        s += p.junction_spacing_m * rng.uniform(0.8, 1.2)
    side = 1.0 if rng.random() < 0.5 else -1.0
    # the junction area: the main road stops this far from the site, the side road starts this
    # far from the main centre line (m), giving turning radii of about 7 m (right) to 11 m
    gap_main = 10
    gap_side = 9.0

    start = 0
    pending = None  # (main segment before the site, side road) awaiting the next segment
    for k, i in enumerate(sites):
        seg = b.add_road(ref[start: i - gap_main + 1], 1, 1, v, lane_width=MAIN_LANE_M,
                         sidewalks=False, name=f"main{k}")
        if pending is not None:
            _t_junction(b, pending[0], seg, pending[1])
        p0 = ref[i] + side * gap_side * lateral(h_ref[i])
        bend = float(rng.uniform(-0.5, 0.5))
        line = heading_profile_line(p0, float(h_ref[i] + side * np.pi / 2), p.side_road_m, bend)
        side_road = b.add_road(line, 1, 1, v_side, lane_width=SIDE_LANE_M, sidewalks=False,
                               name=f"side{k}")
        pending = (seg, side_road)
        start = i + gap_main
        _farm(b, rng, line)
        side = -side
    last = b.add_road(ref[start:], 1, 1, v, lane_width=MAIN_LANE_M, sidewalks=False,
                      name=f"main{len(sites)}")
    if pending is not None:
        _t_junction(b, pending[0], last, pending[1])

    _roadside(b, rng, ref)
    for r in b.handles:
        if b.roads[r.id].name.startswith("side"):
            b.street_furniture(r, spacing_m=40.0)
    clear_props(b, margin_m=1.0)
    return b.finish()


def _t_junction(b: MapBuilder, before, after, side_road) -> None:
    """Main segments `before` (end b) and `after` (end a) and the side road (end a) meet."""
    b.add_junction([(before, "b"), (after, "a"), (side_road, "a")], JunctionControl.PRIORITY,
                   major=(0, 1), crosswalks=False)


def _roadside(b: MapBuilder, rng: np.random.Generator, ref: np.ndarray) -> None:
    """Utility poles on one side of the main road, tree clusters in the fields on both."""
    h = headings(ref)
    lat = lateral(h)
    pole_side = 1.0 if rng.random() < 0.5 else -1.0
    for i in range(10, len(ref) - 10, 45):
        b.add_prop(PropKind.POLE, ref[i] + pole_side * (MAIN_LANE_M + 3.0) * lat[i],
                   (0.3, 0.3, 8.0), float(h[i]))
    for _ in range(int(len(ref) / 60)):
        i = int(rng.integers(0, len(ref)))
        side = 1.0 if rng.random() < 0.5 else -1.0
        center = ref[i] + side * rng.uniform(MAIN_LANE_M + 6.0, 45.0) * lat[i]
        for _t in range(int(rng.integers(3, 12))):
            xy = center + rng.normal(0.0, 6.0, 2)
            b.add_prop(PropKind.TREE, xy, (2.5, 2.5, float(rng.uniform(6.0, 14.0))))


def _farm(b: MapBuilder, rng: np.random.Generator, side_line: np.ndarray) -> None:
    """A farmhouse and a barn beside a side road, some way from the junction."""
    h = headings(side_line)
    i = int(min(len(side_line) - 1, rng.uniform(40.0, 90.0)))
    across = 1.0 if rng.random() < 0.5 else -1.0
    base = side_line[i] + across * 14.0 * lateral(h[i])
    b.add_prop(PropKind.BUILDING, base, (12.0, 9.0, 7.0), float(h[i]))
    barn = base + across * 16.0 * lateral(h[i]) + 6.0 * np.array([np.cos(h[i]), np.sin(h[i])])
    b.add_prop(PropKind.BUILDING, barn, (20.0, 12.0, 9.0), float(h[i]))
