"""Every constant of the paper's expert (appendix A) in one frozen config, plus the decision
thresholds and target speeds the paper leaves to its figure (ours, documented here).

Speeds are km/h where the paper states them in km/h (`*_kmh`), SI otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AheadThresholds:
    """The ahead-vehicle relation (paper: "Relation to ahead vehicle").

    Distance mode (gap < `distance_mode_m`, or gap < `distance_mode_close_m` while the speeds
    differ by less than `distance_mode_dv_mps`): brake below `brake_m`, slow down below
    `slow_down_m`, follow below `follow_m`, else aim for the speed limit. Time-to-collision mode
    otherwise: brake below `brake_ttc_s`, slow down below `slow_down_ttc_s`, follow below
    `follow_ttc_s` (or when the gap is below `follow_gap_m`: a vehicle close ahead is followed
    even when it is not closing in), else the speed limit. The interval of the decision taken
    last step is widened by `hysteresis_m` / `hysteresis_s` on each side (damping).
    """

    distance_mode_m: float = 5.0
    distance_mode_close_m: float = 10.0
    distance_mode_dv_mps: float = 3.0
    brake_m: float = 3.0
    slow_down_m: float = 6.0
    follow_m: float = 10.0  # distance mode only applies below 10 m: there it always follows
    brake_ttc_s: float = 1.5
    slow_down_ttc_s: float = 3.0
    follow_ttc_s: float = 6.0
    follow_gap_m: float = 25.0
    hysteresis_m: float = 1.0
    hysteresis_s: float = 1.5
    near_static_kmh: float = 5.0  # both ego target and ahead speed below: near-static approach
    near_static_target_kmh: float = 10.0
    near_static_min_gap_m: float = 6.0  # closer than this a near-static approach brakes
    slow_down_factor: float = 0.5  # slow down: this share of the ahead vehicle's speed
    follow_min_gap_m: float = 5.0  # following aims for this gap plus the time gap (ours)
    follow_time_gap_s: float = 1.5
    follow_gain_kmh_per_m: float = 1.0
    search_m: float = 50.0  # how far along the route an ahead vehicle is looked for


@dataclass(frozen=True)
class YieldThresholds:
    """Yielding to an emergency vehicle from behind (ours: the paper's expert has no such
    manoeuvre; expert.yield_ev). SI units.

    An emergency vehicle (actor role 2) behind the ego in its lane (centre within the lane's
    half width of the ego's axis, heading within 45 degrees) is yielded to when its bumper gap
    is below `near_m`, or below `detect_m` while it closes in faster than `closing_mps` and
    would reach the ego within `reach_s`. The ego then moves onto a same-direction lane beside
    its route's lane (right first, then left) if that lane has `parallel_m` m of lane beside
    the route ahead beyond the change, and is free: every vehicle on it at least `gap_m` m plus
    `gap_time_s` x the closing speed (bumper to bumper) ahead of / behind the ego, and the
    collision forecast along the new path (at least `check_kmh`) sees nothing. The change takes
    `change_s` x the ego's speed of route length, at least `change_min_m`. Once the vehicle's
    rear is `passed_m` m ahead of the ego's front (or it is gone), the ego changes back under
    the same checks; it also changes back when the lane beside ends within `end_margin_m` m
    beyond a change.
    """

    near_m: float = 20.0
    detect_m: float = 60.0
    closing_mps: float = 0.5
    reach_s: float = 8.0
    parallel_m: float = 40.0
    gap_m: float = 6.0
    gap_time_s: float = 2.0
    check_kmh: float = 10.0
    change_s: float = 2.5
    change_min_m: float = 15.0
    passed_m: float = 5.0
    end_margin_m: float = 10.0


@dataclass(frozen=True)
class PIDGains:
    kp: float
    ki: float
    kd: float
    buffer: int  # frames averaged for the integral term


@dataclass(frozen=True)
class ExpertConfig:
    """The expert's constants. Paper values unless marked 'ours'. A JSON file of any subset
    of them (nested objects for `lon`, `lat`, `ahead`, `yield_ev`) loads with
    `sim.fields.from_file(ExpertConfig, path)`."""

    fps: int = 20
    # safety box for lights and stop signs
    brake_max_mps2: float = -5.0
    safety_low_speed_kmh: float = 30.0
    safety_low_m: float = 3.0
    safety_offset_m: float = 4.0
    # collision forecast
    forecast_radius_m: float = 50.0
    horizon_fast_kmh: float = 80.0
    horizon_slow_frames: int = 40
    horizon_fast_frames: int = 60
    dangerous_after_frames: int = 5  # more than this many consecutive predicted collisions
    dangerous_distance_m: float = 3.0
    # planned waypoints
    n_waypoints: int = 10
    waypoint_spacing_m: float = 1.0
    wpt_low_speed_kmh: float = 20.0
    wpt_low_m: float = 4.0
    wpt_gain_s: float = 0.5
    wpt_offset_m: float = 2.0
    target_point_m: float = 30.0  # ours: the target point lies this far along the route
    # ours: a second, near route point, which tells a bend (the near point on the ego's line)
    # from a route beside the ego (a parking spot's exit: the near point off to the side)
    near_point_m: float = 5.0
    # ours: the route is followed from this far before its first point (a straight lead-in,
    # expert.route_view.with_lead_in), so that an ego parked behind the start merges onto the
    # lane beside it; below the RouteView search window (40 points) so a normal start is found
    lead_in_m: float = 30.0
    # sharp turns: capped inside the junction (paper) and, ours, already on the approach so that
    # the ego enters at the capped speed; the command is that of the next junction this close
    cautious_turn_kmh: float = 30.0
    cautious_decel_mps2: float = 2.0
    cautious_margin_m: float = 3.0
    command_lookahead_m: float = 50.0
    # stop signs: a stop counts below this speed (the leaderboard's threshold)
    full_stop_mps: float = 0.1
    # PID controllers; their steer output is in CARLA units (1 = CARLA's ~70 degree wheel lock),
    # converted to this ego's steer range (ours)
    carla_max_steer_rad: float = 1.22
    lon: PIDGains = PIDGains(0.3, 0.05, 0.0, 20)
    lat: PIDGains = PIDGains(0.8, 0.3, 0.0, 10)
    ahead: AheadThresholds = AheadThresholds()
    yield_ev: YieldThresholds = YieldThresholds()  # ours: yielding to an emergency vehicle
