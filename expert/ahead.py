"""The ahead vehicle on the ego's lane and the ahead decision with hysteresis."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from expert.config import AheadThresholds
from expert.cot import AheadDecision
from expert.route_view import RouteView

# decision levels from closest to freest; thresholds below each level's upper bound
_LEVELS = (AheadDecision.BRAKE, AheadDecision.SLOW_DOWN, AheadDecision.FOLLOW_AHEAD,
           AheadDecision.SPEED_LIMIT)


@dataclass(frozen=True)
class Ahead:
    """The nearest vehicle ahead on the route: row in the actor table, bumper gap (m), its speed
    along the route (m/s), closing speed ego - ahead (m/s), time to collision (s, inf if not
    closing)."""

    row: int
    gap_m: float
    speed_mps: float
    closing_mps: float
    ttc_s: float


def find_ahead(view: RouteView, xy: np.ndarray, heading: np.ndarray, speed: np.ndarray,
               length: np.ndarray, width: np.ndarray, is_vehicle: np.ndarray,
               ego_speed: float, ego_half_length: float, ego_half_width: float,
               lane_half_width_m: float, search_m: float) -> Ahead | None:
    """Vehicles (rows with `is_vehicle`; xy (N, 2) m, heading (N,) rad, speed, length, width
    (N,) m/s, m) on the route ahead that drive along it (within 45 degrees): their centre
    within `lane_half_width_m` of the route, or their body close enough to overlap the ego's
    (centre within ego_half_width + their half width: a car standing across two lanes, as one
    stopped halfway through a lane change); the nearest by route distance."""
    sl = view.span(search_m + 10.0)
    pts = view.route.points[sl]
    ego_xy = view.route.points[view.i]
    cand = np.flatnonzero(is_vehicle & (np.sum((xy - ego_xy) ** 2, axis=1) < (search_m + 15) ** 2))
    if len(cand) == 0 or len(pts) < 2:
        return None
    d2 = np.sum((xy[cand, None, :] - pts[None]) ** 2, axis=2)  # (C, P)
    j = np.argmin(d2, axis=1)
    reach = np.maximum(lane_half_width_m, ego_half_width + width[cand] / 2)
    near = d2[np.arange(len(cand)), j] < reach ** 2
    rh = view.route.heading[sl][j]
    aligned = np.cos(heading[cand] - rh) > math.cos(math.radians(45))
    ok = near & aligned & (j > 0)
    if not ok.any():
        return None
    cand, j, rh = cand[ok], j[ok], rh[ok]
    along = view.s[sl][j] - view.progress_m
    gap = along - ego_half_length - length[cand] / 2
    k = int(np.argmin(along))
    if along[k] > search_m:
        return None
    v_along = float(speed[cand[k]] * math.cos(heading[cand[k]] - rh[k]))
    closing = ego_speed - v_along
    g = max(float(gap[k]), 0.0)
    ttc = g / closing if closing > 1e-3 else math.inf
    return Ahead(int(cand[k]), g, v_along, closing, ttc)


def ahead_decision(a: Ahead, previous: tuple[AheadDecision, bool] | None, target_kmh_of,
                   th: AheadThresholds) -> tuple[AheadDecision, bool]:
    """The paper's five-way ahead decision.

    Distance decides when the gap is below `distance_mode_m`, or below `distance_mode_close_m`
    while the speed difference is under `distance_mode_dv_mps`; otherwise time-to-collision.
    `previous` is last step's (decision, distance mode): when the mode is the same, the
    previous decision's interval is widened by the hysteresis margin. When both the resulting
    target speed (`target_kmh_of(decision)`) and the ahead vehicle's speed are below
    `near_static_kmh`, the decision becomes a near-static approach (a brake when already
    closer than `near_static_min_gap_m`). Returns (decision, distance mode).
    """
    distance_mode = a.gap_m < th.distance_mode_m or (
        a.gap_m < th.distance_mode_close_m and abs(a.closing_mps) < th.distance_mode_dv_mps)
    if distance_mode:
        x, bounds, margin = a.gap_m, (th.brake_m, th.slow_down_m, th.follow_m), th.hysteresis_m
    else:
        x, bounds = a.ttc_s, (th.brake_ttc_s, th.slow_down_ttc_s, th.follow_ttc_s)
        margin = th.hysteresis_s
    prev = previous[0] if previous is not None and previous[1] == distance_mode else None
    decision = _level(x, bounds, prev, margin)
    if not distance_mode and decision == AheadDecision.SPEED_LIMIT:
        reach = th.follow_gap_m + (th.hysteresis_m if prev == AheadDecision.FOLLOW_AHEAD
                                   else 0.0)
        if a.gap_m < reach:
            decision = AheadDecision.FOLLOW_AHEAD
    ahead_kmh = a.speed_mps * 3.6
    if target_kmh_of(decision) < th.near_static_kmh and ahead_kmh < th.near_static_kmh:
        decision = (AheadDecision.NEAR_STATIC_APPROACH if a.gap_m >= th.near_static_min_gap_m
                    else AheadDecision.BRAKE)
    return decision, distance_mode


def _level(x: float, bounds: tuple[float, float, float], previous: AheadDecision | None,
           margin: float) -> AheadDecision:
    """The level whose interval [bounds[k-1], bounds[k]) holds x; the previous level's interval
    is widened by `margin` on both sides first."""
    edges = (-math.inf, *bounds, math.inf)
    if previous in _LEVELS:
        k = _LEVELS.index(previous)
        if edges[k] - margin <= x < edges[k + 1] + margin:
            return previous
    for k, level in enumerate(_LEVELS):
        if x < edges[k + 1]:
            return level
    return AheadDecision.SPEED_LIMIT
