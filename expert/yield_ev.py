"""Yielding to an emergency vehicle from behind (ours; the paper's expert has no such manoeuvre).

When an emergency vehicle (actor role 2) closes in from behind in the ego's lane, a human driver
moves over to a free lane beside, lets it pass and moves back. `EmergencyYield` decides when,
and plans the path as an offset route: the ego's route (M points) with every point shifted
sideways, over a lane change, onto the centre of the same-direction lane beside the route's lane
(`LaneTable.left` / `right`), and later back. The offset route keeps the route's point indices,
so whatever the expert keeps per route point (junction flags, prop clearance) stays valid, and
its planned waypoints are the path the ego actually drives. The lane-change stretch carries
CHANGELANELEFT / CHANGELANERIGHT commands (path class LANE_CHANGE in the CoT).

Thresholds in `expert.config.YieldThresholds` (SI units). Lateral offsets are metres, right of
the route positive (the ego frame's y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from expert.config import YieldThresholds
from expert.route_view import RouteView, to_ego
from sim.actors import ActorTable
from sim.map import LaneTable
from sim.route import Route
from sim.types import ActorKind, RoadOption, Role

ALIGNED_COS = math.cos(math.radians(45))
SIDES = (1, -1)  # right first (the usual side to pull over to), then left
CHANGING = 0.02  # m of lateral shift per m of route: a lane change's stretch


@dataclass(frozen=True)
class Plan:
    """A candidate offset route and what it leads to: `side` (+1 right, -1 left, 0 back on the
    route), the route index where its lane change ends and the lateral offset (m, right
    positive) from the route of the lane it leads to, at the ego's route point."""

    route: Route
    side: int
    end_index: int
    lateral_m: float


def smoothstep(x: np.ndarray) -> np.ndarray:
    """3x^2 - 2x^3 on x clipped to [0, 1]: a lane change's lateral profile (0 to 1)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def side_offsets(lanes: LaneTable, route_lanes: np.ndarray, side: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per route point, the lateral offset (m) from the route lane's centre to its neighbour
    lane on `side` (+1 right, -1 left; nan where there is none) and that neighbour (-1)."""
    rl = np.asarray(route_lanes)
    nb = np.where(rl >= 0, (lanes.right if side > 0 else lanes.left)[np.maximum(rl, 0)], -1)
    w = lanes.width[np.maximum(rl, 0)] + lanes.width[np.maximum(nb, 0)]
    return np.where(nb >= 0, side * w / 2, np.nan), nb


def shifted_route(route: Route, d: np.ndarray, lanes_beside: np.ndarray,
                  half_width: np.ndarray) -> Route:
    """`route` (M points) with point i shifted `d[i]` m sideways (right positive). A point
    shifted past its route lane's edge (`half_width` (M,) m) is on `lanes_beside` (M,); points
    where the shift changes by more than `CHANGING` m per metre carry CHANGELANERIGHT /
    CHANGELANELEFT (the lane change's stretch)."""
    h = route.heading
    pts = route.points + d[:, None] * np.stack([-np.sin(h), np.cos(h)], axis=1)
    heading = h.copy()
    options = route.options.copy()
    if len(pts) > 1:  # the direction of travel along the shifted points
        step = np.diff(pts, axis=0)
        heading[:-1] = np.arctan2(step[:, 1], step[:, 0])
        heading[-1] = heading[-2]
        slope = np.gradient(d) / np.maximum(np.gradient(route.s), 1e-6) if len(d) > 2 else \
            np.zeros(len(d))
        moving = np.abs(slope) > CHANGING
        options[moving] = np.where(slope[moving] > 0, RoadOption.CHANGELANERIGHT,
                                   RoadOption.CHANGELANELEFT)
    beside = (np.abs(d) > half_width) & (lanes_beside >= 0)
    return Route(points=pts, options=options, lanes=np.where(beside, lanes_beside, route.lanes),
                 s=route.s.copy(), heading=heading)


class EmergencyYield:
    """The yield manoeuvre's state for one route (module docstring): on the route (side 0) or
    beside it (side +1 / -1), and the emergency vehicle yielded to."""

    def __init__(self, cfg: YieldThresholds, lanes: LaneTable, route: Route, s: np.ndarray):
        self.cfg, self.lanes, self.route, self.s = cfg, lanes, route, s
        self.offsets = {side: side_offsets(lanes, route.lanes, side) for side in SIDES}
        self.half_width = lanes.width[np.maximum(route.lanes, 0)] / 2  # (M,) m
        self.side = 0
        self.ev_id = -1
        self.change_end = -1  # route index where the last lane change ends

    # ---- what the expert asks each step ----------------------------------------------------
    def proposals(self, table: ActorTable, view: RouteView, lane_half_width_m: float,
                  ego_half_length_m: float) -> list[Plan]:
        """Candidate plans this step, in order of preference (empty: keep the current path).
        Out of the lane when an emergency vehicle closes in from behind; back once it passed
        (or is gone) or the lane beside ends. The caller checks them (`lane_free` and its
        collision forecast) and `commit`s the first that passes."""
        i = view.i
        if i < self.change_end:  # a lane change under way is driven to its end
            return []
        change_m = max(self.cfg.change_min_m, self.cfg.change_s * float(table.speed[0]))
        if self.side == 0:
            row = self.closing_in(table, lane_half_width_m, ego_half_length_m)
            if row < 0:
                return []
            self.ev_id = int(table.id[row])
            return [p for side in SIDES if (p := self._out(view, side, change_m)) is not None]
        if self._gone_by(table, ego_half_length_m) or self._lane_ends(i, change_m):
            return [self._back(view, change_m)]
        return []

    def commit(self, plan: Plan) -> None:
        """Take `plan` (one of `proposals`'s)."""
        self.side, self.change_end = plan.side, plan.end_index
        if plan.side == 0:
            self.ev_id = -1

    def closing_in(self, table: ActorTable, lane_half_width_m: float, ego_half_length_m: float
                   ) -> int:
        """Row of the nearest emergency vehicle behind the ego in its lane that must be let by
        (`YieldThresholds`), -1 when none."""
        cfg = self.cfg
        rows = 1 + np.flatnonzero(table.role[1:] == Role.EMERGENCY)
        if len(rows) == 0:
            return -1
        e_h, e_v = float(table.heading[0]), float(table.speed[0])
        rel = to_ego(table.xy[rows], table.xy[0], e_h)
        dh = table.heading[rows] - e_h
        gap = -rel[:, 0] - ego_half_length_m - table.length[rows] / 2
        closing = table.speed[rows] * np.cos(dh) - e_v
        reach = np.where(closing > cfg.closing_mps, gap / np.maximum(closing, 1e-6), np.inf)
        behind = (rel[:, 0] < 0) & (np.abs(rel[:, 1]) < lane_half_width_m) & (
            np.cos(dh) > ALIGNED_COS) & (gap > -1.0)
        must = behind & ((gap < cfg.near_m) | ((gap < cfg.detect_m) & (reach < cfg.reach_s)))
        if not must.any():
            return -1
        return int(rows[must][np.argmin(gap[must])])

    def lane_free(self, table: ActorTable, lateral_m: float, lane_half_width_m: float,
                  ego_half_length_m: float) -> bool:
        """Whether no vehicle or bicycle is on the lane whose centre lies `lateral_m` m right of
        the ego (ego frame) within the gap the ego needs ahead and behind (bumper to bumper:
        `gap_m` plus `gap_time_s` x the speed at which they close in)."""
        cfg = self.cfg
        kind = table.kind[1:]
        rows = 1 + np.flatnonzero((kind == ActorKind.VEHICLE) | (kind == ActorKind.BICYCLE))
        if len(rows) == 0:
            return True
        e_h, e_v = float(table.heading[0]), float(table.speed[0])
        rel = to_ego(table.xy[rows], table.xy[0], e_h)
        v = table.speed[rows] * np.cos(table.heading[rows] - e_h)
        on_lane = np.abs(rel[:, 1] - lateral_m) < lane_half_width_m + 0.5 * table.width[rows]
        ahead = rel[:, 0] >= 0
        bumper = np.abs(rel[:, 0]) - ego_half_length_m - table.length[rows] / 2
        closing = np.where(ahead, e_v - v, v - e_v)
        need = cfg.gap_m + cfg.gap_time_s * np.maximum(closing, 0.0)
        return not (on_lane & (bumper < need)).any()

    # ---- parts -------------------------------------------------------------------------------
    def _out(self, view: RouteView, side: int, change_m: float) -> Plan | None:
        """The plan onto the lane on `side`, if that lane runs beside the route far enough; it
        comes back to the route before that lane ends (should the change back not be taken
        earlier)."""
        i, s = view.i, self.s
        off, nb = self.offsets[side]
        j = int(np.searchsorted(s, s[i] + change_m + self.cfg.parallel_m))
        if j >= len(s) or np.isnan(off[i: j + 1]).any():
            return None
        gaps = np.flatnonzero(np.isnan(off[i:]))
        d0 = self.offset_now(view)
        d = d0 + (np.nan_to_num(off) - d0) * smoothstep((s - s[i]) / change_m)
        if len(gaps):
            d *= 1.0 - smoothstep((s - s[i + int(gaps[0])] + change_m) / change_m)
        d[:i] = d0
        return Plan(shifted_route(self.route, d, nb, self.half_width), side,
                    self._end(i, change_m), float(off[i]))

    def _back(self, view: RouteView, change_m: float) -> Plan:
        """The plan back onto the route."""
        i, s = view.i, self.s
        _, nb = self.offsets[self.side]
        d = self.offset_now(view) * (1.0 - smoothstep((s - s[i]) / change_m))
        d[:i] = d[i]
        return Plan(shifted_route(self.route, d, nb, self.half_width), 0,
                    self._end(i, change_m), 0.0)

    def _end(self, i: int, change_m: float) -> int:
        """The route index `change_m` m past index `i` (the end of a change starting there)."""
        return min(int(np.searchsorted(self.s, self.s[i] + change_m)), len(self.s) - 1)

    def offset_now(self, view: RouteView) -> float:
        """The current path's lateral offset (m, right positive) from the route at the ego's
        route point."""
        i = view.i
        h = float(self.route.heading[i])
        d = view.route.points[i] - self.route.points[i]
        return float(-d[0] * math.sin(h) + d[1] * math.cos(h))

    def _gone_by(self, table: ActorTable, ego_half_length_m: float) -> bool:
        """Whether the vehicle yielded to has passed the ego (its rear `passed_m` ahead of the
        ego's front) or is gone."""
        hit = np.flatnonzero(table.id == self.ev_id)
        if len(hit) == 0:
            return True
        r = int(hit[0])
        rel = to_ego(table.xy[r: r + 1], table.xy[0], float(table.heading[0]))[0]
        return rel[0] - ego_half_length_m - table.length[r] / 2 > self.cfg.passed_m

    def _lane_ends(self, i: int, change_m: float) -> bool:
        """Whether the lane beside stops running along the route within a change (plus the
        margin) ahead."""
        off, _ = self.offsets[self.side]
        j = int(np.searchsorted(self.s, self.s[i] + change_m + self.cfg.end_margin_m))
        return bool(np.isnan(off[i: min(j, len(off) - 1) + 1]).any())


__all__ = ["EmergencyYield", "Plan", "shifted_route", "side_offsets", "smoothstep"]
