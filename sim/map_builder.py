"""Building blocks for map builders: roads with lanes, sidewalks and kerbs, junctions with
connectors, stop lines, lights, stop signs and crosswalks, and props. `MapBuilder.finish()`
packs everything into an immutable `sim.map.Map` with a matching highway-env `RoadNetwork`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from highway_env.road.lane import LineType, PolyLaneFixedWidth, StraightLane
from highway_env.road.road import RoadNetwork

from sim.geometry import (
    bezier,
    boxes_overlap,
    headings,
    lateral,
    offset,
    polyline_length,
    resample,
    wrap_angle,
)
from sim.map import (
    Crosswalk,
    Junction,
    LaneInfo,
    LaneTable,
    LightController,
    Map,
    PointGrid,
    PropKind,
    Props,
    Road,
    Sidewalk,
    StopSign,
    TrafficLight,
    TriggerBox,
    WalkGraph,
)
from sim.types import JunctionControl, LaneKind, RoadOption

MAX_LINKS = 6
CROSSWALK_M = 3.0
SIDEWALK_M = 2.5
TRIGGER_M = 5.0
FOOTPRINT_M = (8.0, 2.5)  # the largest vehicle (a truck): length, width (m)
CAR_FOOTPRINT_M = (5.5, 2.1)  # the largest car (the emergency vehicle): length, width (m)


@dataclass
class RoadHandle:
    """A road being built: lanes of each direction ordered centre -> kerb.

    `fwd` travels along the centre line (from end "a" to end "b"), `bwd` against it.
    """

    id: int
    centerline: np.ndarray
    fwd: list[int]
    bwd: list[int]
    half_width_fwd: float
    half_width_bwd: float
    sidewalk_nodes: dict[str, list[int]] = field(default_factory=dict)

    def incoming(self, end: str) -> list[int]:
        """Lanes arriving at `end` ("a" or "b")."""
        return self.fwd if end == "b" else self.bwd

    def outgoing(self, end: str) -> list[int]:
        return self.bwd if end == "b" else self.fwd


@dataclass
class _Lane:
    polyline: np.ndarray
    width: float
    speed: float
    kind: LaneKind
    road: int
    junction: int
    turn: RoadOption
    priority: int
    node_from: str
    node_to: str
    line_types: tuple[int, int]
    left: int = -1
    right: int = -1
    succ: list[int] = field(default_factory=list)
    pred: list[int] = field(default_factory=list)
    hold_s: float = np.nan
    light: int = -1
    stop_sign: int = -1


class MapBuilder:
    """Accumulates lanes, junctions, signals, walkways and props, then `finish()`es a `Map`."""

    def __init__(self, name: str, seed: int, params: dict):
        self.name = name
        self.seed = seed
        self.params = dict(params)
        self.rng = np.random.default_rng(seed)
        self.lanes: list[_Lane] = []
        self.roads: list[Road] = []
        self.handles: list[RoadHandle] = []
        self.junctions: list[Junction] = []
        self.lights: list[TrafficLight] = []
        self.controllers: list[LightController] = []
        self.stop_signs: list[StopSign] = []
        self.crosswalks: list[Crosswalk] = []
        self.sidewalks: list[Sidewalk] = []
        self.walk_nodes: list[np.ndarray] = []
        self.walk_edges: list[tuple[int, int, int]] = []
        self.props: list[tuple[int, float, float, float, float, float, float]] = []

    # ---- lanes and roads --------------------------------------------------------------------
    def add_lane(self, polyline: np.ndarray, width: float, speed_mps: float,
                 kind: LaneKind = LaneKind.DRIVING, road: int = -1, junction: int = -1,
                 turn: RoadOption = RoadOption.LANEFOLLOW, priority: int = 0,
                 nodes: tuple[str, str] | None = None,
                 line_types: tuple[int, int] = (LineType.NONE, LineType.NONE)) -> int:
        """Add one lane along `polyline` (K, 2); returns its id."""
        lane_id = len(self.lanes)
        a, b = nodes or (f"L{lane_id}a", f"L{lane_id}b")
        self.lanes.append(_Lane(resample(np.asarray(polyline, float), 1.0), width, speed_mps,
                                LaneKind(kind), road, junction, RoadOption(turn), priority, a, b,
                                line_types))
        return lane_id

    def link(self, a: int, b: int) -> None:
        """Lane `b` follows lane `a`."""
        if b not in self.lanes[a].succ:
            self.lanes[a].succ.append(b)
            self.lanes[b].pred.append(a)

    def add_road(self, centerline: np.ndarray, lanes_fwd: int, lanes_bwd: int,
                 speed_mps: float, lane_width: float = 3.5,
                 bike: tuple[bool, bool] = (False, False),
                 parking: tuple[bool, bool] = (False, False), sidewalks: bool = True,
                 name: str = "") -> RoadHandle:
        """A two-way (or one-way) road along `centerline` (K, 2) with lanes on both sides.

        `bike` / `parking` say, per direction (fwd, bwd), whether a 1.5 m bike lane or a 2.5 m
        parking lane runs at the kerb. Sidewalks of 2.5 m lie outside the kerbs.
        """
        road_id = len(self.roads)
        centerline = resample(np.asarray(centerline, float), 1.0)
        groups = []
        half = []
        lane_ids: dict[str, list[int]] = {}
        for side, n, has_bike, has_park in (("fwd", lanes_fwd, bike[0], parking[0]),
                                            ("bwd", lanes_bwd, bike[1], parking[1])):
            spec = [(LaneKind.DRIVING, lane_width)] * n
            if has_bike and n:
                spec.append((LaneKind.BIKE, 1.5))
            if has_park and n:
                spec.append((LaneKind.PARKING, 2.5))
            base = centerline if side == "fwd" else centerline[::-1]
            nodes = (f"R{road_id}{side}a", f"R{road_id}{side}b")
            ids = []
            lat = 0.0
            for i, (kind, w) in enumerate(spec):
                left = LineType.CONTINUOUS if i == 0 else LineType.STRIPED
                if kind != LaneKind.DRIVING or (i + 1 < len(spec) and spec[i + 1][0] != kind):
                    left = LineType.CONTINUOUS if i == 0 else left
                right = LineType.CONTINUOUS if i == len(spec) - 1 or spec[i + 1][0] != kind \
                    else LineType.STRIPED
                ids.append(self.add_lane(offset(base, lat + w / 2), w, speed_mps, kind, road_id,
                                         nodes=nodes, line_types=(left, right)))
                lat += w
            for a, b in itertools.pairwise(ids):
                if self.lanes[a].kind == self.lanes[b].kind == LaneKind.DRIVING:
                    self.lanes[a].right, self.lanes[b].left = b, a
            lane_ids[side] = ids
            half.append(lat)
            if ids:
                groups.append(tuple(ids))
        handle = RoadHandle(road_id, centerline, lane_ids["fwd"], lane_ids["bwd"], half[0], half[1])
        self.roads.append(Road(road_id, name or f"road{road_id}", tuple(groups), speed_mps))
        self.handles.append(handle)
        if sidewalks:
            for sign, h in ((1.0, half[0]), (-1.0, half[1])):
                line = offset(centerline, sign * (h + SIDEWALK_M / 2))
                sw = Sidewalk(len(self.sidewalks), road_id, line, SIDEWALK_M)
                self.sidewalks.append(sw)
                pts = resample(line, 25.0) if polyline_length(line) > 30 else line[[0, -1]]
                nodes = [self._walk_node(p) for p in pts]
                for u, v in itertools.pairwise(nodes):
                    self.walk_edges.append((u, v, -1))
                key = "right" if sign > 0 else "left"
                handle.sidewalk_nodes[key] = [nodes[0], nodes[-1]]
        return handle

    def _walk_node(self, p: np.ndarray) -> int:
        self.walk_nodes.append(np.asarray(p, float))
        return len(self.walk_nodes) - 1

    # ---- junctions --------------------------------------------------------------------------
    def add_junction(self, arms: list[tuple[RoadHandle, str]], control: JunctionControl,
                     major: tuple[int, ...] = (), crosswalks: bool = True,
                     timing: tuple[float, float, float] = (10.0, 3.0, 1.0)) -> int:
        """Join road ends: `arms` lists (road, end) pairs whose `end` ("a" / "b") touches the
        junction. Builds connector lanes for straight, left and right movements, the stop lines,
        traffic lights (SIGNALIZED: opposite arms share a phase; `timing` = green / yellow /
        all-red s) or stop signs (ALL_WAY_STOP: every arm; PRIORITY: arms not in `major`),
        crosswalks over every arm, and the corner and crossing edges of the walk graph.
        """
        jid = len(self.junctions)
        ends = []
        for road, end in arms:
            cl = road.centerline
            p, q = (cl[-1], cl[-2]) if end == "b" else (cl[0], cl[1])
            out = (p - q) / np.linalg.norm(p - q)  # pointing into the junction
            ends.append((road, end, p, np.arctan2(out[1], out[0])))
        center = np.mean([e[2] for e in ends], axis=0)
        if len(ends) == 2:
            # a bend: the corner point is where the two road axes meet
            (_, _, p0, h0), (_, _, p1, h1) = ends
            center = _ray_meet(p0, h0, p1, h1, fallback=center)
        connectors: list[int] = []
        entries: list[int] = []
        for ai, (road, end, _p, h_in) in enumerate(ends):
            inc = [i for i in road.incoming(end) if self.lanes[i].kind != LaneKind.PARKING]
            if not inc:
                continue
            cw = CROSSWALK_M if crosswalks else 0.0
            for lane in inc:
                ln = self.lanes[lane]
                ln.hold_s = polyline_length(ln.polyline) - cw - 0.5
                entries.append(lane)
            for bi, (road_o, end_o, _q, h_o) in enumerate(ends):
                if bi == ai:
                    continue
                h_out = wrap_angle(h_o + np.pi)
                dh = float(wrap_angle(h_out - h_in))
                if abs(dh) > np.deg2rad(150):
                    continue
                turn = (RoadOption.STRAIGHT if abs(dh) < np.deg2rad(30)
                        else RoadOption.RIGHT if dh > 0 else RoadOption.LEFT)
                if len(ends) == 2:
                    turn = RoadOption.LANEFOLLOW
                out = [i for i in road_o.outgoing(end_o) if self.lanes[i].kind != LaneKind.PARKING]
                pairs = _movement_pairs(inc, out, self.lanes, turn)
                is_major = ai in major
                for a, b in pairs:
                    prio = _priority(control, is_major, turn)
                    line = bezier(self.lanes[a].polyline[-1], h_in, self.lanes[b].polyline[0],
                                  h_out)
                    kind = self.lanes[a].kind
                    c = self.add_lane(line, self.lanes[a].width, min(self.lanes[a].speed,
                                      self.lanes[b].speed), kind, -1, jid, turn, prio,
                                      nodes=(self.lanes[a].node_to, self.lanes[b].node_from))
                    self.link(a, c)
                    self.link(c, b)
                    connectors.append(c)
        poly = _junction_polygon(ends)
        self.junctions.append(Junction(jid, center, poly, JunctionControl(control),
                                       tuple(connectors), tuple(entries)))
        self._signals(jid, ends, control, major, timing, crosswalks)
        if crosswalks:
            self._crosswalks(jid, ends)
        self._corners(ends)
        return jid

    def _signals(self, jid: int, ends: list, control: JunctionControl, major: tuple[int, ...],
                 timing: tuple[float, float, float], crosswalks: bool) -> None:
        phases: dict[int, list[int]] = {}
        for ai, (road, end, _p, h_in) in enumerate(ends):
            for lane in road.incoming(end):
                ln = self.lanes[lane]
                if ln.kind == LaneKind.PARKING or np.isnan(ln.hold_s):
                    continue
                stop_xy = _point_at(ln.polyline, ln.hold_s)
                lat = lateral(h_in) * ln.width / 2
                stop_line = np.stack([stop_xy - lat, stop_xy + lat])
                trig = TriggerBox(stop_xy - TRIGGER_M / 2 * np.array([np.cos(h_in), np.sin(h_in)]),
                                  np.array([TRIGGER_M / 2, ln.width / 2]), float(h_in))
                kerb = road.half_width_fwd if end == "b" else road.half_width_bwd
                side_xy = _point_at(ln.polyline, ln.hold_s) + lateral(h_in) * (
                    kerb - _lane_offset(self.lanes, road.incoming(end), lane) + 0.6)
                facing = float(wrap_angle(h_in + np.pi))
                if control == JunctionControl.SIGNALIZED and ln.kind == LaneKind.DRIVING:
                    light = TrafficLight(len(self.lights), len(self.controllers), jid, lane,
                                         ln.hold_s, stop_line, trig, side_xy, facing)
                    self.lights.append(light)
                    ln.light = light.id
                    phases.setdefault(_phase_of(ends, ai), []).append(light.id)
                elif control == JunctionControl.SIGNALIZED and ln.kind == LaneKind.BIKE:
                    # the bike lane obeys the head of the driving lane beside it
                    beside = [i for i in road.incoming(end) if self.lanes[i].light >= 0]
                    ln.light = self.lanes[beside[-1]].light if beside else -1
                elif control == JunctionControl.ALL_WAY_STOP or (
                        control == JunctionControl.PRIORITY and ai not in major):
                    sign = StopSign(len(self.stop_signs), jid, lane, ln.hold_s, stop_line, trig,
                                    side_xy, facing)
                    self.stop_signs.append(sign)
                    ln.stop_sign = sign.id
        if phases:
            offset_s = float(self.rng.uniform(0.0, sum(timing) * len(phases)))
            self.controllers.append(LightController(
                len(self.controllers), jid, tuple(tuple(v) for _k, v in sorted(phases.items())),
                *timing, offset_s))

    def _crosswalks(self, jid: int, ends: list) -> None:
        for road, end, p, h in ends:
            if "left" not in road.sidewalk_nodes:
                continue
            d = np.array([np.cos(h), np.sin(h)])
            lat = lateral(h)
            # the road's fwd side is on the right of its centre line: relative to the direction
            # pointing into the junction that is +lat at end "b", -lat at end "a"
            sgn = 1.0 if end == "b" else -1.0
            right = sgn * road.half_width_fwd
            left = -sgn * road.half_width_bwd
            lo, hi = min(left, right), max(left, right)
            mid = p - d * CROSSWALK_M / 2
            a, b = mid - d * CROSSWALK_M / 2, mid + d * CROSSWALK_M / 2
            poly = np.stack([a + lat * lo, b + lat * lo, b + lat * hi, a + lat * hi])
            rows = []
            for lane in road.incoming(end):
                L = polyline_length(self.lanes[lane].polyline)
                rows.append((lane, L - CROSSWALK_M, L))
            for lane in road.outgoing(end):
                rows.append((lane, 0.0, CROSSWALK_M))
            k = 1 if end == "b" else 0
            na = road.sidewalk_nodes["left"][k]
            nb = road.sidewalk_nodes["right"][k]
            ends_xy = np.stack([self.walk_nodes[na], self.walk_nodes[nb]])
            cw = Crosswalk(len(self.crosswalks), jid, poly, ends_xy, np.asarray(rows, float))
            self.crosswalks.append(cw)
            self.walk_edges.append((na, nb, cw.id))

    def _corners(self, ends: list) -> None:
        """Join the sidewalk ends of angularly neighbouring arms around each corner, through the
        point where the two sidewalk lines meet (so the path keeps to the kerb side)."""
        if not ends:
            return
        center = np.mean([e[2] for e in ends], axis=0)
        arms = []
        for road, end, p, h in ends:
            k = 1 if end == "b" else 0
            tips = [road.sidewalk_nodes[side][k] for side in ("left", "right")
                    if side in road.sidewalk_nodes]
            arms.append((float(np.arctan2(*(p - center)[::-1])), tips, float(h)))
        arms.sort(key=lambda a: a[0])
        for x, (th_a, tips_a, h_a) in enumerate(arms):
            th_b, tips_b, h_b = arms[(x + 1) % len(arms)]
            if (len(arms) < 2) or not tips_a or not tips_b:
                continue
            # arm a's tip on its counter-clockwise side, arm b's on its clockwise side
            u = max(tips_a, key=lambda n: wrap_angle(self._angle(n, center) - th_a))
            v = min(tips_b, key=lambda n: wrap_angle(self._angle(n, center) - th_b))
            pu, pv = self.walk_nodes[u], self.walk_nodes[v]
            m = _ray_meet(pu, h_a, pv, h_b, fallback=None)
            if m is None or np.linalg.norm(m - pu) > 40 or np.linalg.norm(m - pv) > 40:
                self.walk_edges.append((u, v, -1))
            else:
                c = self._walk_node(m)
                self.walk_edges += [(u, c, -1), (c, v, -1)]

    def _angle(self, node: int, center: np.ndarray) -> float:
        d = self.walk_nodes[node] - center
        return float(np.arctan2(d[1], d[0]))

    # ---- props ------------------------------------------------------------------------------
    def add_prop(self, kind: int, center: np.ndarray, size: tuple[float, float, float],
                 yaw: float = 0.0) -> None:
        """A static prop: kind from `PropKind`, center (2,) m, size length / width / height m."""
        self.props.append((kind, float(center[0]), float(center[1]), *map(float, size),
                           float(yaw)))

    def street_furniture(self, road: RoadHandle, spacing_m: float = 20.0,
                         parked_share: float = 0.6) -> None:
        """Poles and trees along the outer edge of the sidewalks, parked cars in parking lanes."""
        cl = road.centerline
        h = headings(cl)
        for sign, half in ((1.0, road.half_width_fwd), (-1.0, road.half_width_bwd)):
            line = offset(cl, sign * (half + SIDEWALK_M + 0.6))
            n = len(line)
            for i in range(int(spacing_m / 2), n - 6, int(spacing_m)):
                kind = PropKind.TREE if self.rng.random() < 0.5 else PropKind.POLE
                size = (1.2, 1.2, 5.0 + 2 * self.rng.random()) if kind == PropKind.TREE else (
                    0.3, 0.3, 6.0)
                self.add_prop(kind, line[i], size, float(h[i]))
        for lane in road.fwd + road.bwd:
            ln = self.lanes[lane]
            if ln.kind != LaneKind.PARKING:
                continue
            pts, hh = ln.polyline, headings(ln.polyline)
            s = 8.0
            while s < len(pts) - 8:
                if self.rng.random() < parked_share:
                    i = int(s)
                    self.add_prop(PropKind.PARKED_CAR, pts[i], (4.6, 1.9, 1.5), float(hh[i]))
                s += 6.5 + 2.0 * self.rng.random()

    def buildings_in(self, lo: np.ndarray, hi: np.ndarray, min_m: float = 10.0) -> None:
        """Fill the rectangle lo..hi (2,) m with a row of buildings along each side."""
        size = hi - lo
        if np.any(size < min_m):
            return
        depth = min(14.0, size.min() / 2)
        for axis in (0, 1):
            other = 1 - axis
            x = lo[axis] + 1.0
            while x < hi[axis] - 6.0:
                w = min(8.0 + 10.0 * self.rng.random(), hi[axis] - 1.0 - x)
                for side in (lo[other] + depth / 2, hi[other] - depth / 2):
                    c = np.zeros(2)
                    c[axis], c[other] = x + w / 2, side
                    sz = (w - 1.0, depth - 1.0) if axis == 0 else (depth - 1.0, w - 1.0)
                    self.add_prop(PropKind.BUILDING, c, (sz[0], sz[1], 8 + 25 * self.rng.random()))
                x += w
            if size[other] < 2 * depth + 2:
                break

    # ---- finish -----------------------------------------------------------------------------
    def finish(self) -> Map:
        """Pack everything into a `Map`."""
        L = len(self.lanes)
        counts = np.array([len(ln.polyline) for ln in self.lanes])
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        points = np.concatenate([ln.polyline for ln in self.lanes])
        heading = np.concatenate([headings(ln.polyline) for ln in self.lanes])
        length = np.array([polyline_length(ln.polyline) for ln in self.lanes])

        def pad(lists):
            out = -np.ones((L, MAX_LINKS), np.int64)
            for i, v in enumerate(lists):
                out[i, :len(v)] = v[:MAX_LINKS]
            return out

        network = RoadNetwork()
        index = []
        for ln in self.lanes:
            pts = ln.polyline
            straight = len(pts) < 3 or np.max(np.abs(np.diff(headings(pts)[:-1]))) < 1e-6
            if straight:
                lane = StraightLane(pts[0], pts[-1], ln.width, ln.line_types, speed_limit=ln.speed,
                                    priority=ln.priority)
            else:
                lane = PolyLaneFixedWidth([tuple(p) for p in pts], ln.width, ln.line_types,
                                          speed_limit=ln.speed, priority=ln.priority)
            k = len(network.graph.get(ln.node_from, {}).get(ln.node_to, []))
            network.add_lane(ln.node_from, ln.node_to, lane)
            index.append((ln.node_from, ln.node_to, k))

        lanes = LaneTable(
            points=points, point_heading=heading, start=start, count=counts,
            spacing=length / np.maximum(counts - 1, 1), length=length,
            width=np.array([ln.width for ln in self.lanes]),
            speed_limit=np.array([ln.speed for ln in self.lanes]),
            kind=np.array([ln.kind for ln in self.lanes], np.int64),
            road=np.array([ln.road for ln in self.lanes], np.int64),
            junction=np.array([ln.junction for ln in self.lanes], np.int64),
            turn=np.array([ln.turn for ln in self.lanes], np.int64),
            priority=np.array([ln.priority for ln in self.lanes], np.int64),
            left=np.array([ln.left for ln in self.lanes], np.int64),
            right=np.array([ln.right for ln in self.lanes], np.int64),
            successors=pad([ln.succ for ln in self.lanes]),
            predecessors=pad([ln.pred for ln in self.lanes]),
            hold_s=np.array([ln.hold_s for ln in self.lanes]),
            light=np.array([ln.light for ln in self.lanes], np.int64),
            stop_sign=np.array([ln.stop_sign for ln in self.lanes], np.int64),
            conflict=self._conflicts(FOOTPRINT_M),
            conflict_car=self._conflicts(CAR_FOOTPRINT_M),
            network_index=tuple(index),
        )
        info = tuple(LaneInfo(i, tuple(x.id for x in self.lights if x.lane_id == i),
                              tuple(x.id for x in self.stop_signs if x.lane_id == i))
                     for i in range(L))
        nodes = np.asarray(self.walk_nodes, float).reshape(-1, 2)
        edges = np.asarray([e[:2] for e in self.walk_edges], np.int64).reshape(-1, 2)
        props = np.asarray(self.props, float).reshape(-1, 7)
        lo = points.min(axis=0) - 30.0
        hi = points.max(axis=0) + 30.0
        return Map(
            name=self.name, seed=self.seed, params=self.params, network=network, lanes=lanes,
            lane_info=info, roads=tuple(self.roads), junctions=tuple(self.junctions),
            lights=tuple(self.lights), controllers=tuple(self.controllers),
            stop_signs=tuple(self.stop_signs), crosswalks=tuple(self.crosswalks),
            sidewalks=tuple(self.sidewalks),
            walk_graph=WalkGraph(nodes, edges, np.asarray([e[2] for e in self.walk_edges],
                                                          np.int64)),
            props=Props(props[:, 0].astype(np.int64), props[:, 1:3], props[:, 3:6], props[:, 6]),
            bounds=np.stack([lo, hi]),
            _grid=PointGrid(points, np.repeat(np.arange(L), counts)),
        )

    def _conflicts(self, footprint_m: tuple[float, float]) -> np.ndarray:
        """Connectors of one junction conflict when vehicles of `footprint_m` (length, width m)
        on them could touch: such a box slid along one centre line overlaps one slid along the
        other. Connectors that leave the same entry lane do not conflict (their vehicles follow
        each other)."""
        L = len(self.lanes)
        out = np.zeros((L, L), bool)
        fl, fw = footprint_m
        for j in self.junctions:
            c = list(j.connectors)
            for x, a in enumerate(c):
                pa = self.lanes[a].polyline
                ha = headings(pa)
                for b in c[x + 1:]:
                    if self.lanes[a].pred == self.lanes[b].pred:
                        continue
                    pb = self.lanes[b].polyline
                    hit = boxes_overlap(pa[:, None], ha[:, None], fl, fw, pb[None],
                                        headings(pb)[None], fl, fw)
                    if hit.any():
                        out[a, b] = out[b, a] = True
        return out


def _point_at(polyline: np.ndarray, s: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return np.array([np.interp(s, cum, polyline[:, 0]), np.interp(s, cum, polyline[:, 1])])


def _lane_offset(lanes: list[_Lane], group: list[int], lane: int) -> float:
    """Distance from the centre line to the centre of `lane` within its group (m)."""
    off = 0.0
    for i in group:
        if i == lane:
            return off + lanes[i].width / 2
        off += lanes[i].width
    raise ValueError(f"lane {lane} is not in group {group}")


def _movement_pairs(inc: list[int], out: list[int], lanes: list[_Lane], turn: RoadOption
                    ) -> list[tuple[int, int]]:
    """Which entry lanes feed which exit lanes for one movement (lists ordered centre -> kerb).

    Straight: driving lanes pair up from the centre; bikes go to the exit's bike lane (or its
    kerb-side driving lane). Right: the kerb-most driving lane (and the bike lane). Left: the
    centre-most driving lane. Bends: everything pairs up.
    """
    d_in = [i for i in inc if lanes[i].kind == LaneKind.DRIVING]
    d_out = [i for i in out if lanes[i].kind == LaneKind.DRIVING]
    b_in = [i for i in inc if lanes[i].kind == LaneKind.BIKE]
    b_out = [i for i in out if lanes[i].kind == LaneKind.BIKE] or d_out[-1:]
    if not d_in or not d_out:
        return []
    pairs: list[tuple[int, int]] = []
    if turn in (RoadOption.STRAIGHT, RoadOption.LANEFOLLOW):
        pairs += list(zip(d_in, d_out, strict=False))
        if len(d_in) > len(d_out):
            pairs += [(i, d_out[-1]) for i in d_in[len(d_out):]]
    elif turn == RoadOption.RIGHT:
        pairs.append((d_in[-1], d_out[-1]))
    else:
        pairs.append((d_in[0], d_out[0]))
    if b_in and turn != RoadOption.LEFT:
        pairs.append((b_in[0], b_out[0]))
    return pairs


def _priority(control: JunctionControl, is_major: bool, turn: RoadOption) -> int:
    """Right-of-way rank of a movement: higher goes first when requests conflict."""
    if control == JunctionControl.PRIORITY:
        return (3 if turn != RoadOption.LEFT else 2) if is_major else 1
    if control == JunctionControl.SIGNALIZED:
        return 2 if turn != RoadOption.LEFT else 1
    return 1


def _phase_of(ends: list, arm: int) -> int:
    """Opposite arms share a phase: the phase is the arm's axis (0: along x, 1: along y)."""
    h = ends[arm][3]
    return int(abs(np.cos(h)) < abs(np.sin(h)))


def _ray_meet(p0: np.ndarray, h0: float, p1: np.ndarray, h1: float,
              fallback: np.ndarray | None) -> np.ndarray | None:
    """Where the line through p0 along h0 meets the line through p1 along h1 (else fallback)."""
    d0 = np.array([np.cos(h0), np.sin(h0)])
    d1 = np.array([np.cos(h1), np.sin(h1)])
    m = np.stack([d0, -d1], axis=1)
    if abs(np.linalg.det(m)) < 1e-6:
        return fallback
    t = np.linalg.solve(m, p1 - p0)
    return p0 + t[0] * d0


def _junction_polygon(ends: list) -> np.ndarray:
    """The junction area: the convex hull of the road-end cross sections."""
    pts = []
    for road, end, p, h in ends:
        lat = lateral(h)
        sgn = 1.0 if end == "b" else -1.0
        pts.append(p + lat * sgn * road.half_width_fwd)
        pts.append(p - lat * sgn * road.half_width_bwd)
    return _convex_hull(np.asarray(pts))


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain: (K, 2) hull vertices."""
    p = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(seq):
        out: list[np.ndarray] = []
        for q in seq:
            while len(out) >= 2 and _cross(out[-1] - out[-2], q - out[-2]) <= 0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.asarray(lower[:-1] + upper[:-1])
