"""The map: a highway-env `RoadNetwork` plus what CARLA maps have and highway-env lacks.

A `Map` is immutable once built (see `sim.map_builder`). Lanes carry integer ids and are also kept
as dense centre polylines (about 1 m between points) packed in one array, so that placing actors
on lanes and projecting points onto lanes are single vectorised numpy calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from highway_env.road.road import RoadNetwork

from sim.geometry import lateral
from sim.types import JunctionControl, LaneKind, RoadOption


class PropKind:
    """Static prop kinds (integers stored in `Props.kind`)."""

    BUILDING = 0
    POLE = 1
    TREE = 2
    PARKED_CAR = 3


@dataclass(frozen=True)
class Road:
    """A road segment between two junctions (or a map edge).

    `groups` holds the same-direction lane groups, each ordered from the centre line to the
    kerb (left to right in the direction of travel); bike and parking lanes sit at the kerb end.
    """

    id: int
    name: str
    groups: tuple[tuple[int, ...], ...]
    speed_limit_mps: float


@dataclass(frozen=True)
class Junction:
    """A junction area: its polygon (K, 2), control type, connector lanes and entry lanes."""

    id: int
    center: np.ndarray
    polygon: np.ndarray
    control: JunctionControl
    connectors: tuple[int, ...]
    entries: tuple[int, ...]


@dataclass(frozen=True)
class TriggerBox:
    """An oriented box on the ground: center (2,) m, half extents (along, across) m, yaw rad."""

    center: np.ndarray
    half_extent: np.ndarray
    yaw: float

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether points (N, 2) lie inside: (N,) bool."""
        d = np.atleast_2d(xy) - self.center
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        along = d[:, 0] * c + d[:, 1] * s
        across = -d[:, 0] * s + d[:, 1] * c
        return (np.abs(along) <= self.half_extent[0]) & (np.abs(across) <= self.half_extent[1])

    def corners(self) -> np.ndarray:
        """(4, 2) corners, counter-clockwise in the x-right y-down picture."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        a = np.array([c, s]) * self.half_extent[0]
        b = np.array([-s, c]) * self.half_extent[1]
        return np.stack([self.center + a - b, self.center + a + b, self.center - a + b,
                         self.center - a - b])


@dataclass(frozen=True)
class TrafficLight:
    """One light head controlling one entry lane of a signalized junction.

    The stop line is the segment `stop_line` (2, 2) across the lane at arc length `stop_s`;
    the trigger volume covers the lane just before it (CARLA places it the same way).
    """

    id: int
    controller_id: int
    junction_id: int
    lane_id: int
    stop_s: float
    stop_line: np.ndarray
    trigger: TriggerBox
    pole_xy: np.ndarray
    facing_yaw: float  # direction the lamps face (towards approaching traffic), rad


@dataclass(frozen=True)
class LightController:
    """Cycles its phases: each phase gives green to a set of lights, then yellow, then all red."""

    id: int
    junction_id: int
    phases: tuple[tuple[int, ...], ...]
    green_s: float
    yellow_s: float
    all_red_s: float
    offset_s: float

    @property
    def cycle_s(self) -> float:
        return len(self.phases) * (self.green_s + self.yellow_s + self.all_red_s)


@dataclass(frozen=True)
class StopSign:
    """A stop sign for one entry lane: stop line at `stop_s`, trigger box before it."""

    id: int
    junction_id: int
    lane_id: int
    stop_s: float
    stop_line: np.ndarray
    trigger: TriggerBox
    sign_xy: np.ndarray
    facing_yaw: float


@dataclass(frozen=True)
class Crosswalk:
    """A zebra crossing: polygon (4, 2), the two kerb ends `ends` (2, 2), and the lanes it
    crosses as rows (lane_id, s_from, s_to) in `lanes` (M, 3)."""

    id: int
    junction_id: int
    polygon: np.ndarray
    ends: np.ndarray
    lanes: np.ndarray


@dataclass(frozen=True)
class Sidewalk:
    """A sidewalk strip along one side of a road: centre polyline (K, 2) and width (m)."""

    id: int
    road_id: int
    polyline: np.ndarray
    width_m: float


@dataclass(frozen=True)
class WalkGraph:
    """Where pedestrians walk: nodes (Q, 2) m, undirected edges (E, 2) node ids, and for each
    edge the crosswalk id it uses (-1 for a sidewalk edge)."""

    nodes: np.ndarray
    edges: np.ndarray
    edge_crosswalk: np.ndarray

    def neighbours(self, node: int) -> np.ndarray:
        """Edge ids touching `node`."""
        return np.flatnonzero((self.edges[:, 0] == node) | (self.edges[:, 1] == node))


@dataclass(frozen=True)
class Props:
    """Static props: kind (R,), center (R, 2) m, size (R, 3) length / width / height m, yaw (R,)."""

    kind: np.ndarray
    center: np.ndarray
    size: np.ndarray
    yaw: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)


@dataclass(frozen=True)
class LaneTable:
    """All lanes as arrays. L lanes, P packed polyline points, S max successors.

    points (P, 2) m and point_heading (P,) rad: the centre polylines, lane `i` owning rows
    `start[i] : start[i] + count[i]`, evenly spaced `spacing[i]` m (about 1 m) apart.
    length (L,) m, width (L,) m, speed_limit (L,) m/s, kind (L,) LaneKind, road (L,), junction
    (L,) (-1 outside junctions), turn (L,) RoadOption, priority (L,) right-of-way rank,
    left / right (L,) same-direction neighbour ids (-1 none), successors / predecessors (L, S)
    (-1 padded), hold_s (L,) arc length of the stop line on junction entries (nan elsewhere),
    light (L,) / stop_sign (L,) ids controlling the lane (-1 none), conflict (L, L) bool: two
    junction connectors whose paths cross or merge for the largest vehicle (a truck, 8 x 2.5 m:
    its body swings wide on tight turns), conflict_car (L, L) bool: the same for cars (up to
    5.5 x 2.1 m; a subset of `conflict`).
    """

    points: np.ndarray
    point_heading: np.ndarray
    start: np.ndarray
    count: np.ndarray
    spacing: np.ndarray
    length: np.ndarray
    width: np.ndarray
    speed_limit: np.ndarray
    kind: np.ndarray
    road: np.ndarray
    junction: np.ndarray
    turn: np.ndarray
    priority: np.ndarray
    left: np.ndarray
    right: np.ndarray
    successors: np.ndarray
    predecessors: np.ndarray
    hold_s: np.ndarray
    light: np.ndarray
    stop_sign: np.ndarray
    conflict: np.ndarray
    conflict_car: np.ndarray
    network_index: tuple[tuple[str, str, int], ...]

    def __post_init__(self) -> None:
        z = self.points[:, 0] + 1j * self.points[:, 1]
        dz = np.zeros_like(z)
        dz[:-1] = z[1:] - z[:-1]
        last = self.start + self.count - 1
        dz[last] = 0.0  # never step from one lane into the next one's points
        extra = {"points_z": z, "delta_z": dz, "unit_conj": np.exp(-1j * self.point_heading),
                 "inv_spacing": 1.0 / self.spacing, "last_k": (self.count - 1).astype(float)}
        for k, v in extra.items():
            object.__setattr__(self, k, v)

    def __len__(self) -> int:
        return len(self.length)

    def polyline(self, lane: int) -> np.ndarray:
        """The centre polyline (K, 2) of one lane."""
        return self.points[self.start[lane]: self.start[lane] + self.count[lane]]

    def pose_complex(self, lane: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centre-line points at arc length s (N,) m on lanes (N,) as complex x + iy (N,), and
        the conjugate unit heading exp(-i heading) (N,) there. The fast path of `pose`."""
        k = np.minimum(s * self.inv_spacing[lane], self.last_k[lane])
        i0 = k.astype(np.int64)  # s >= 0, so truncation is floor
        idx = self.start[lane] + i0
        return self.points_z[idx] + (k - i0) * self.delta_z[idx], self.unit_conj[idx]

    def pose(self, lane: np.ndarray, s: np.ndarray, d: np.ndarray | float = 0.0
             ) -> tuple[np.ndarray, np.ndarray]:
        """World pose of points at arc length s (N,) m and lateral offset d (m, right positive)
        on lanes (N,). Returns xy (N, 2) m and heading (N,) rad. s is clipped to the lane."""
        lane = np.asarray(lane)
        sp = self.spacing[lane]
        k = np.clip(np.asarray(s, float) / sp, 0.0, self.count[lane] - 1.000001)
        i0 = np.floor(k).astype(np.int64)
        f = (k - i0)[..., None]
        idx = self.start[lane] + i0
        xy = self.points[idx] * (1.0 - f) + self.points[idx + 1] * f
        h = self.point_heading[idx]
        if np.ndim(d) or d != 0.0:
            xy = xy + np.asarray(d, float)[..., None] * lateral(h)
        return xy, h


@dataclass(frozen=True)
class Map:
    """A built map. Everything a world, a sensor or a planner needs to know about the static scene.

    `network` is highway-env's `RoadNetwork` holding the same lanes (`lanes.network_index[i]`
    is lane i's (from, to, index) there).
    """

    name: str
    seed: int
    params: dict
    network: RoadNetwork
    lanes: LaneTable
    lane_info: tuple[LaneInfo, ...]
    roads: tuple[Road, ...]
    junctions: tuple[Junction, ...]
    lights: tuple[TrafficLight, ...]
    controllers: tuple[LightController, ...]
    stop_signs: tuple[StopSign, ...]
    crosswalks: tuple[Crosswalk, ...]
    sidewalks: tuple[Sidewalk, ...]
    walk_graph: WalkGraph
    props: Props
    bounds: np.ndarray  # (2, 2) min / max corner, m
    _grid: PointGrid = field(repr=False, compare=False, default=None)

    # ---- queries ----------------------------------------------------------------------------
    def project(self, xy: np.ndarray, heading: float | None = None, kinds: tuple[int, ...] = (
            LaneKind.DRIVING,), max_dist_m: float = 6.0) -> tuple[int, float, float]:
        """Project a point onto the nearest lane (of the given kinds), preferring lanes whose
        direction matches `heading` (rad) within 90 degrees.

        Returns (lane id, s m, d m right of the centre line); lane -1 when none within
        `max_dist_m`.
        """
        cand = self._grid.near(np.asarray(xy, float))
        if len(cand) == 0:
            return -1, 0.0, 0.0
        lt = self.lanes
        lane_of = self._grid.lane_of_point[cand]
        mask = np.zeros(8, bool)
        mask[list(kinds)] = True
        rel = np.asarray(xy, float) - lt.points[cand]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        cost = dist + np.where(mask[lt.kind[lane_of]], 0.0, 1e6)
        if heading is not None:
            dh = np.abs((lt.point_heading[cand] - heading + np.pi) % (2 * np.pi) - np.pi)
            cost = cost + np.where(dh > np.pi / 2, 1e3, dh)
        j = int(np.argmin(cost))
        if cost[j] >= 1e3 or dist[j] > max_dist_m:
            return -1, 0.0, 0.0
        p = cand[j]
        lane = int(lane_of[j])
        h = lt.point_heading[p]
        along = rel[j, 0] * np.cos(h) + rel[j, 1] * np.sin(h)
        across = -rel[j, 0] * np.sin(h) + rel[j, 1] * np.cos(h)
        s = float(np.clip((p - lt.start[lane]) * lt.spacing[lane] + along, 0.0, lt.length[lane]))
        return lane, s, float(across)

    def track(self, lane: int, s_guess: float, xy: np.ndarray, heading: float
              ) -> tuple[int, float, float]:
        """Re-project a point that was on `lane` near arc length `s_guess` (m): a cheap local
        step along that lane, falling back to `project` when the point has left it."""
        lt = self.lanes
        if lane >= 0 and 0.0 <= s_guess <= lt.length[lane]:
            i = int(s_guess * lt.inv_spacing[lane])
            i = min(i, int(lt.count[lane]) - 1)
            p = lt.start[lane] + i
            h = float(lt.point_heading[p])
            dx = float(xy[0] - lt.points[p, 0])
            dy = float(xy[1] - lt.points[p, 1])
            c, sn = math.cos(h), math.sin(h)
            along, across = dx * c + dy * sn, -dx * sn + dy * c
            s = i * float(lt.spacing[lane]) + along
            dh = abs((heading - h + math.pi) % (2 * math.pi) - math.pi)
            if 0.0 <= s <= lt.length[lane] and abs(across) < lt.width[lane] / 2 and dh < 1.0:
                return lane, s, across
        return self.project(xy, heading, kinds=(LaneKind.DRIVING, LaneKind.BIKE,
                                                LaneKind.PARKING))

    def lights_affecting(self, lane: int, xy: np.ndarray | None = None) -> list[TrafficLight]:
        """Lights controlling `lane`; with `xy` (2,), only those whose trigger volume holds it."""
        out = [self.lights[i] for i in self.lane_info[lane].lights]
        return [x for x in out if xy is None or bool(x.trigger.contains(xy)[0])]

    def stop_signs_affecting(self, lane: int, xy: np.ndarray | None = None) -> list[StopSign]:
        """Stop signs controlling `lane`; with `xy` (2,), only those whose trigger holds it."""
        out = [self.stop_signs[i] for i in self.lane_info[lane].stop_signs]
        return [x for x in out if xy is None or bool(x.trigger.contains(xy)[0])]


@dataclass(frozen=True)
class LaneInfo:
    """Per-lane facts that are not arrays: the signals on it and its name in the network."""

    id: int
    lights: tuple[int, ...]
    stop_signs: tuple[int, ...]


class PointGrid:
    """A uniform grid over lane polyline points for nearest-lane queries (CSR layout).

    Each point is filed under its own cell and the 8 around it, so one cell lists every point
    within `cell_m` of any position inside it.
    """

    def __init__(self, points: np.ndarray, lane_of_point: np.ndarray, cell_m: float = 6.0):
        self.cell = cell_m
        self.lane_of_point = lane_of_point
        self.origin = points.min(axis=0) - 2 * cell_m
        ij = np.floor((points - self.origin) / cell_m).astype(np.int64)
        self.shape = ij.max(axis=0) + 3
        di, dj = np.meshgrid([-1, 0, 1], [-1, 0, 1], indexing="ij")
        keys = ((ij[:, 0, None] + di.ravel()) * self.shape[1] + ij[:, 1, None] + dj.ravel())
        owner = np.repeat(np.arange(len(points)), 9)
        order = np.argsort(keys.ravel(), kind="stable")
        self.members = owner[order]
        self.bounds = np.searchsorted(keys.ravel()[order],
                                      np.arange(self.shape[0] * self.shape[1] + 1))

    def near(self, xy: np.ndarray) -> np.ndarray:
        """Indices of points filed under the cell holding `xy` (2,)."""
        i = int((xy[0] - self.origin[0]) // self.cell)
        j = int((xy[1] - self.origin[1]) // self.cell)
        if not (0 <= i < self.shape[0] and 0 <= j < self.shape[1]):
            return self.members[:0]
        k = i * self.shape[1] + j
        return self.members[self.bounds[k]: self.bounds[k + 1]]


__all__ = [
    "Crosswalk", "Junction", "LaneInfo", "LaneTable", "LightController", "Map", "PointGrid",
    "PropKind", "Props", "Road", "RoadOption", "Sidewalk", "StopSign", "TrafficLight",
    "TriggerBox", "WalkGraph",
]
