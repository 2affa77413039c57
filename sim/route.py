"""Route planning on a map, like CARLA's GlobalRoutePlanner: a lane-level graph searched with
Dijkstra, turned into dense waypoints (about 1 m apart) with a navigation command per point.

The graph has one edge per lane successor (cost: the length still to drive on the lane) and one
per same-direction neighbour outside junctions (a lane change: cost `change_cost_m`, the
lane-change distance plus a penalty, so that routes with fewer changes win). A lane change is
drawn as a smooth transition (a smoothstep blend over up to `LANE_CHANGE_M` m) from the old
lane's centre line to the new one's, never on a junction connector; its points carry
CHANGELANELEFT / CHANGELANERIGHT. Points on junction connectors carry the connector's `turn`
(LEFT / RIGHT / STRAIGHT; bends LANEFOLLOW); all others LANEFOLLOW.

Frames as in `sim.geometry`: a positive heading change is a right turn and the right-hand
neighbour lane lies at positive lateral offset.
"""

from __future__ import annotations

import heapq
from collections import OrderedDict
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from sim.map import Map
from sim.types import LaneKind, RoadOption

LANE_CHANGE_M = 25.0  # longest lane-change transition, m
MIN_LANE_CHANGE_M = 6.0  # shortest transition a lane change may be squeezed into, m
CHANGE_MARGIN_M = 5.0  # straight driving kept before and after changes in a road section, m
LANE_CHANGE_PENALTY_M = 15.0  # extra cost of a lane change on top of its length, m
MAX_CHANGES_PER_SECTION = 4  # lane changes allowed between two junctions
RAW_STEP_M = 0.25  # sample step of the raw path before resampling, m
SPACING_M = 1.0  # spacing of route points, m

_FOLLOW, _LEFT, _RIGHT = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Route:
    """A dense route. M points.

    points (M, 2) world m, about 1 m apart (evenly spaced, ends exact); options (M,) int
    RoadOption per point; lanes (M,) lane id per point (during a lane change: the old lane for
    the first half of the transition, the new one after); s (M,) m arc length on that lane;
    heading (M,) rad, the direction of travel along the route.
    """

    points: np.ndarray
    options: np.ndarray
    lanes: np.ndarray
    s: np.ndarray
    heading: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @property
    def length_m(self) -> float:
        """Length of the route polyline, m."""
        if len(self.points) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def option_at(self, i: int) -> RoadOption:
        """The navigation command at point `i`."""
        return RoadOption(int(self.options[i]))


def _change_length(room_m: float, k: int) -> float | None:
    """Transition length (m) of each of `k` lane changes sharing `room_m` m of one road
    section, or None when they do not fit (see `_section_layout`)."""
    if k == 0:
        return 0.0 if room_m >= -1e-9 else None
    margin = min(CHANGE_MARGIN_M, 0.15 * room_m)
    c = min(LANE_CHANGE_M, (room_m - 2 * margin) / k)
    return c if c >= MIN_LANE_CHANGE_M else None


class RoutePlanner:
    """The lane graph of one map, built once; plans routes between lane positions or points.

    Only DRIVING lanes take part. `change_cost_m` is the cost of one lane-change edge (m).
    """

    def __init__(self, world_map: Map,
                 change_cost_m: float = LANE_CHANGE_M + LANE_CHANGE_PENALTY_M):
        self.map = world_map
        self.change_cost_m = float(change_cost_m)
        lt = world_map.lanes
        n = len(lt)
        drive = lt.kind == LaneKind.DRIVING
        free = drive & (lt.junction == -1)
        self.drivable = drive
        self.length = lt.length.astype(float)
        self.succ: list[list[int]] = [
            [int(j) for j in lt.successors[i] if j >= 0 and drive[j]] if drive[i] else []
            for i in range(n)]
        # lane-change edges: (neighbour, kind)
        self.changes: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        for i in np.flatnonzero(free):
            for nb, kind in ((lt.left[i], _LEFT), (lt.right[i], _RIGHT)):
                if nb >= 0 and free[nb]:
                    self.changes[int(i)].append((int(nb), kind))

    # ---- search -----------------------------------------------------------------------------
    def _search(self, start: tuple[int, float], goal: tuple[int, float]
                ) -> list[tuple[int, int]]:
        """Dijkstra over states (lane, changes in the current section, in start section).

        A state's distance is the route length (m) to the lane's start-equivalent point (arc
        length 0, neighbours mapped by fraction of length). Returns the path as (lane, edge kind
        that entered it) pairs, the first with kind -1.
        """
        a, s0 = start
        g, sg = goal
        f0 = s0 / max(self.length[a], 1e-9)
        fg = sg / max(self.length[g], 1e-9)

        def room(lane: int, first: bool, end_f: float) -> float:
            return (end_f - (f0 if first else 0.0)) * self.length[lane]

        src = (a, 0, True)
        dist: dict[tuple[int, int, bool], float] = {src: -f0 * self.length[a]}
        parent: dict[tuple[int, int, bool], tuple[tuple[int, int, bool], int] | None] = {
            src: None}
        heap: list[tuple[float, int, tuple]] = [(dist[src], 0, src)]
        done: set[tuple[int, int, bool]] = set()
        best_goal: tuple[float, tuple[int, int, bool]] | None = None
        found = False
        while heap:
            d, tag, state = heapq.heappop(heap)
            if tag == 1:  # the cheapest goal entry: every other route costs at least d
                best_goal = (d, state)
                break
            if state in done:
                continue
            done.add(state)
            lane, k, first = state
            if lane == g and _change_length(room(lane, first, fg), k) is not None:
                found = True
                heapq.heappush(heap, (d + fg * self.length[g], 1, state))
            if _change_length(room(lane, first, 1.0), k) is not None:
                for nxt in self.succ[lane]:
                    ns = (nxt, 0, False)
                    nd = d + self.length[lane]
                    if nd < dist.get(ns, np.inf):
                        dist[ns], parent[ns] = nd, (state, _FOLLOW)
                        heapq.heappush(heap, (nd, 0, ns))
            if k < MAX_CHANGES_PER_SECTION:
                for nxt, kind in self.changes[lane]:
                    ns = (nxt, k + 1, first)
                    nd = d + self.change_cost_m
                    if nd < dist.get(ns, np.inf):
                        dist[ns], parent[ns] = nd, (state, kind)
                        heapq.heappush(heap, (nd, 0, ns))
        if not found or best_goal is None:
            raise ValueError(f"no route from lane {a} (s={s0:.1f} m) to lane {g} (s={sg:.1f} m)")
        path = []
        state = best_goal[1]
        while True:
            p = parent[state]
            path.append((state[0], -1 if p is None else p[1]))
            if p is None:
                break
            state = p[0]
        return path[::-1]

    # ---- geometry ---------------------------------------------------------------------------
    def _section_samples(self, lanes: list[int], kinds: list[int], f_in: float, f_out: float
                         ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Raw samples of one road section: lanes[0] .. lanes[k] joined by k lane changes
        (kinds[i] is the change into lanes[i]), driven from fraction f_in to f_out of the lane
        length. Returns pieces of (xy (n, 2), lane (n,), s (n,), option (n,))."""
        lt = self.map.lanes
        k = len(lanes) - 1
        L0 = self.length[lanes[-1]]  # metres <-> fraction on the last lane, as `_search` does
        room = (f_out - f_in) * L0
        c = _change_length(room, k)
        if c is None:
            raise ValueError(f"lane changes do not fit in {room:.1f} m on lane {lanes[-1]}")
        pieces = []

        def follow(lane: int, fa: float, fb: float) -> None:
            sa, sb = fa * self.length[lane], fb * self.length[lane]
            n = max(int(np.ceil((sb - sa) / RAW_STEP_M)), 1) + 1
            s = np.linspace(sa, sb, n)
            ln = np.full(n, lane)
            xy, _h = lt.pose(ln, s)
            opt = np.full(n, int(lt.turn[lane]) if lt.junction[lane] >= 0
                          else int(RoadOption.LANEFOLLOW))
            pieces.append((xy, ln, s, opt))

        if k == 0:
            follow(lanes[0], f_in, f_out)
            return pieces
        margin = min(CHANGE_MARGIN_M, 0.15 * room)
        f = f_in + margin / L0
        follow(lanes[0], f_in, f)
        for i in range(k):
            la, lb = lanes[i], lanes[i + 1]
            fb = f + c / L0
            n = max(int(np.ceil(c / RAW_STEP_M)), 1) + 1
            t = np.linspace(0.0, 1.0, n)
            fr = f + (fb - f) * t
            sa, sb = fr * self.length[la], fr * self.length[lb]
            xa, _ = lt.pose(np.full(n, la), sa)
            xb, _ = lt.pose(np.full(n, lb), sb)
            w = (t * t * (3.0 - 2.0 * t))[:, None]
            xy = (1.0 - w) * xa + w * xb
            second = t >= 0.5
            opt = RoadOption.CHANGELANERIGHT if kinds[i + 1] == _RIGHT else \
                RoadOption.CHANGELANELEFT
            pieces.append((xy, np.where(second, lb, la), np.where(second, sb, sa),
                           np.full(n, int(opt))))
            f = fb
        follow(lanes[k], f, f_out)
        return pieces

    def _dense(self, path: list[tuple[int, int]], f0: float, fg: float) -> Route:
        """Turn a lane path into a Route at SPACING_M."""
        sections: list[tuple[list[int], list[int]]] = []
        for lane, kind in path:
            if kind in (-1, _FOLLOW):
                sections.append(([lane], [kind]))
            else:
                sections[-1][0].append(lane)
                sections[-1][1].append(kind)
        pieces = []
        for i, (lanes, kinds) in enumerate(sections):
            f_in = f0 if i == 0 else 0.0
            f_out = fg if i == len(sections) - 1 else 1.0
            pieces += self._section_samples(lanes, kinds, f_in, f_out)
        xy = np.concatenate([p[0] for p in pieces])
        lane = np.concatenate([p[1] for p in pieces])
        s = np.concatenate([p[2] for p in pieces])
        opt = np.concatenate([p[3] for p in pieces])
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 1e-6])
        xy, lane, s, opt = xy[keep], lane[keep], s[keep], opt[keep]
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        total = cum[-1]
        if total < 1e-6:
            _p, h = self.map.lanes.pose(lane[:1], s[:1])
            return Route(xy[:1].copy(), opt[:1].copy(), lane[:1].copy(), s[:1].copy(), h)
        m = max(int(np.ceil(total / SPACING_M - 1e-9)), 1) + 1
        q = np.linspace(0.0, total, m)
        j = np.clip(np.searchsorted(cum, q, side="right") - 1, 0, len(cum) - 2)
        u = ((q - cum[j]) / np.maximum(cum[j + 1] - cum[j], 1e-12))[:, None]
        pts = xy[j] * (1.0 - u) + xy[j + 1] * u
        same = lane[j] == lane[j + 1]
        out_s = np.where(same, s[j] + (s[j + 1] - s[j]) * u[:, 0], s[j] + (q - cum[j]))
        out_s = np.clip(out_s, 0.0, self.length[lane[j]])
        g = np.gradient(pts, axis=0)
        head = np.arctan2(g[:, 1], g[:, 0])
        pts[-1] = xy[-1]
        return Route(pts, opt[j].astype(np.int64), lane[j].astype(np.int64), out_s, head)

    # ---- public -----------------------------------------------------------------------------
    def plan_lanes(self, start: tuple[int, float], goal: tuple[int, float]) -> Route:
        """Plan from (lane id, s m) to (lane id, s m); both lanes must be DRIVING lanes."""
        for name, (lane, _s) in (("start", start), ("goal", goal)):
            if not (0 <= lane < len(self.length)) or not self.drivable[lane]:
                raise ValueError(f"{name} lane {lane} is not a driving lane")
        a, s0 = start[0], float(np.clip(start[1], 0.0, self.length[start[0]]))
        g, sg = goal[0], float(np.clip(goal[1], 0.0, self.length[goal[0]]))
        path = self._search((a, s0), (g, sg))
        return self._dense(path, s0 / max(self.length[a], 1e-9), sg / max(self.length[g], 1e-9))

    def locate(self, xy: np.ndarray, heading: float | None, name: str) -> tuple[int, float]:
        """Project a world point (2,) m onto the nearest DRIVING lane: (lane, s m)."""
        p = np.asarray(xy, float).reshape(2)
        lane, s, _d = self.map.project(p, heading, kinds=(LaneKind.DRIVING,))
        if lane < 0:
            raise ValueError(f"{name} point ({p[0]:.2f}, {p[1]:.2f}) is not near a driving lane"
                             f" of map {self.map.name!r}")
        return lane, s

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray, start_heading: float | None = None,
             goal_heading: float | None = None) -> Route:
        """Plan between two world points (2,) m, optionally with headings (rad) to pick the
        direction of travel."""
        start = self.locate(start_xy, start_heading, "start")
        goal = self.locate(goal_xy, goal_heading, "goal")
        try:
            return self.plan_lanes(start, goal)
        except ValueError as e:
            a, b = np.asarray(start_xy, float), np.asarray(goal_xy, float)
            raise ValueError(f"no route from start point ({a[0]:.2f}, {a[1]:.2f}) to goal point "
                             f"({b[0]:.2f}, {b[1]:.2f}) on map {self.map.name!r}: {e}") from e

    def random_route(self, rng: np.random.Generator, min_length_m: float, max_tries: int = 50,
                     change_prob: float = 0.3) -> Route:
        """A random route of at least `min_length_m` m: a random start on a DRIVING lane outside
        junctions, a random walk over successors (with a lane change at probability
        `change_prob` per road section) until `min_length_m` m are covered and the walk is back
        outside a junction, then `plan_lanes` between the two ends. Tries again (up to
        `max_tries` times) when the planned route comes out shorter."""
        lt = self.map.lanes
        cand = np.flatnonzero(self.drivable & (lt.junction == -1))
        if len(cand) == 0:
            raise ValueError(f"map {self.map.name!r} has no driving lanes outside junctions")
        weights = self.length[cand] / self.length[cand].sum()
        for _ in range(max_tries):
            a = int(rng.choice(cand, p=weights))
            s0 = float(rng.uniform(0.0, 0.8 * self.length[a]))
            lane, s, walked = a, s0, 0.0
            target = min_length_m * float(rng.uniform(1.1, 1.4))
            goal = None
            for _step in range(10_000):
                if self.changes[lane] and rng.random() < change_prob:
                    nb = self.changes[lane][int(rng.integers(len(self.changes[lane])))][0]
                    lane, s = nb, s * self.length[nb] / max(self.length[lane], 1e-9)
                rest = self.length[lane] - s
                if walked + rest >= target and lt.junction[lane] == -1:
                    goal = (lane, s + (target - walked))
                    break
                nxt = self.succ[lane]
                if not nxt:
                    break
                walked += rest
                lane, s = nxt[int(rng.integers(len(nxt)))], 0.0
            if goal is None:
                continue
            try:
                route = self.plan_lanes((a, s0), goal)
            except ValueError:
                continue
            if route.length_m >= min_length_m:
                return route
        raise ValueError(f"no random route of at least {min_length_m:.0f} m found on map "
                         f"{self.map.name!r} in {max_tries} tries")


_PLANNERS: OrderedDict[int, RoutePlanner] = OrderedDict()
_MAX_PLANNERS = 8


def planner_for(world_map: Map) -> RoutePlanner:
    """The RoutePlanner of a map, built on first use and kept for the last few maps used.

    Keyed by `id(world_map)`: a cached planner holds its map, so the id cannot be reused by
    another map while the entry lives; the identity check guards it anyway.
    """
    key = id(world_map)
    planner = _PLANNERS.get(key)
    if planner is not None and planner.map is world_map:
        _PLANNERS.move_to_end(key)
        return planner
    planner = RoutePlanner(world_map)
    _PLANNERS[key] = planner
    while len(_PLANNERS) > _MAX_PLANNERS:
        _PLANNERS.popitem(last=False)
    return planner


def plan_route(world_map: Map, start_xy: np.ndarray, goal_xy: np.ndarray,
               start_heading: float | None = None, goal_heading: float | None = None) -> Route:
    """Plan a route between world points (2,) m on `world_map` (see `RoutePlanner.plan`).

    Raises ValueError naming the point when start or goal is not within 6 m of a driving lane,
    or when no path exists.
    """
    return planner_for(world_map).plan(start_xy, goal_xy, start_heading, goal_heading)


def plan_route_through(world_map: Map, waypoints_xy: np.ndarray,
                       start_heading: float | None = None) -> Route:
    """Plan through sparse waypoints (K, 2) m in order, as the leaderboard interpolates a route
    file's trajectory: one `plan_route` per consecutive pair, joined (the shared joint point kept
    once). Each leg starts with the heading the previous one arrived with."""
    wp = np.asarray(waypoints_xy, float).reshape(-1, 2)
    if len(wp) < 2:
        raise ValueError(f"need at least two waypoints, got {len(wp)}")
    planner = planner_for(world_map)
    legs: list[Route] = []
    heading = start_heading
    for a, b in pairwise(wp):
        leg = planner.plan(a, b, heading)
        legs.append(leg)
        heading = float(leg.heading[-1])
    parts = [legs[0]] + [Route(*(np.asarray(f)[1:] for f in (
        r.points, r.options, r.lanes, r.s, r.heading))) for r in legs[1:]]
    return Route(*(np.concatenate([getattr(r, f) for r in parts])
                   for f in ("points", "options", "lanes", "s", "heading")))


def random_route(world_map: Map, rng: np.random.Generator, min_length_m: float,
                 max_tries: int = 50) -> Route:
    """A random route of at least `min_length_m` m (see `RoutePlanner.random_route`);
    deterministic given the state of `rng`."""
    return planner_for(world_map).random_route(rng, min_length_m, max_tries)


__all__ = ["Route", "RoutePlanner", "plan_route", "plan_route_through", "planner_for",
           "random_route"]
