"""The expert driver: privileged world state in, control and a CoT record out, every step.

    expert = Expert(world.map, route)
    (throttle, steer, brake), cot = expert.step(world)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from expert.ahead import ahead_decision, find_ahead
from expert.config import ExpertConfig
from expert.cot import (
    AheadDecision,
    CollisionActor,
    CoT,
    FinalDecision,
    PathClass,
    ahead_target_kmh,
    decide,
)
from expert.forecast import (
    StaticObstacles,
    pid_control,
    predict_collisions,
    roll_actors,
    roll_ego,
)
from expert.formulas import collision_horizon_frames, first_waypoint_distance_m, safety_distance_m
from expert.hazards import SafetyBox, SignalHazards
from expert.navigation import current_lane, navigation
from expert.pid import PID
from expert.route_view import RouteView, to_ego, with_lead_in
from expert.yield_ev import EmergencyYield, Plan
from sim.actors import ActorTable
from sim.collisions import static_id
from sim.ego import EgoConfig
from sim.map import Map
from sim.route import Route
from sim.types import ActorKind, RoadOption

_ACTOR = {ActorKind.VEHICLE: CollisionActor.VEHICLE,
          ActorKind.PEDESTRIAN: CollisionActor.PEDESTRIAN,
          ActorKind.BICYCLE: CollisionActor.BICYCLE,
          ActorKind.STATIC: CollisionActor.STATIC}


MOVING_MPS = 0.5
FOLLOWER_LATERAL_M = 1.5  # an actor behind within this of the ego's axis follows in its lane
# props are left out of the forecast while the ego keeps to a stretch of its route whose
# clearance to every prop exceeds the ego's lateral half extent plus its offset from the route
# plus this margin (m): the rollout follows the route closer than that (it cuts a junction
# turn's corner by a few tenths of a metre)
STATIC_MARGIN_M = 0.5


class Expert:
    """The paper's rule-based expert (appendix A) following one route."""

    def __init__(self, world_map: Map, route: Route, config: ExpertConfig | None = None,
                 ego: EgoConfig | None = None):
        self.map = world_map
        self.cfg = config or ExpertConfig()
        self.fixed_ego = ego is not None  # else the world's ego config, from the first step
        self._set_ego(ego or EgoConfig())
        self.dt = 1.0 / self.cfg.fps
        self.statics = StaticObstacles.of_props(world_map.props)
        self.reset(route)

    def reset(self, route: Route) -> None:
        route = with_lead_in(route, self.cfg.lead_in_m)
        self.route_view = RouteView(route)
        self.view = self.route_view  # the path driven: the route, or an offset of it
        self.route_clearance = self.statics.clearance(route.points)  # per route point, m
        self.static_clearance = self.route_clearance  # the same for the path driven
        self.yielder = EmergencyYield(self.cfg.yield_ev, self.map.lanes, route, self.route_view.s)
        self.last_target_kmh = 0.0
        self.in_junction = self.map.lanes.junction[route.lanes] >= 0  # per route point
        self.lon = PID(self.cfg.lon)
        self.lat = PID(self.cfg.lat)
        self.signals = SignalHazards(self.map, self.cfg)
        self.previous_ahead: tuple[AheadDecision, bool] | None = None
        self.streak: dict[int, int] = {}  # actor id -> consecutive predicted collisions
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _set_ego(self, ego: EgoConfig) -> None:
        self.ego_cfg = ego
        self.steer_scale = self.cfg.carla_max_steer_rad / ego.max_steer_rad

    # ---- one step -------------------------------------------------------------------------
    def step(self, world) -> tuple[tuple[float, float, float], CoT]:
        """Control (throttle, steer, brake) and the CoT for the world's current state."""
        if not self.fixed_ego and self.ego_cfg is not world.config.ego:
            self._set_ego(world.config.ego)
        cfg, e = self.cfg, world.ego
        lt = self.map.lanes
        self.view.update(e.xy)
        table = world.actors()
        accel, yaw_rate = self._motion(table)
        kmh = e.speed * 3.6
        half_len = self.ego_cfg.length_m / 2
        self._yield(world, table, accel, yaw_rate, half_len)
        # lights and stop signs
        box = SafetyBox.ahead_of(e.xy, e.heading, half_len, self.ego_cfg.width_m,
                                 safety_distance_m(kmh, cfg))
        lanes_ahead = self._route_lanes(box.half[0] * 2 + 30.0)
        light_hazard, light_state, sign_hazard = self.signals.check(
            box, lanes_ahead, world.light_state, e.speed)
        # ahead vehicle
        others = slice(1, None)
        kinds = table.kind[others]
        vehicle = (kinds == ActorKind.VEHICLE) | (kinds == ActorKind.BICYCLE)
        nav = navigation(world, self.view, self.in_junction, cfg, half_len)
        lane, limit_kmh = nav.lane, nav.speed_limit_kmh
        ahead = find_ahead(self.view, table.xy[others], table.heading[others],
                           table.speed[others], table.length[others], table.width[others],
                           vehicle, e.speed, half_len, self.ego_cfg.width_m / 2,
                           float(lt.width[lane]) / 2, cfg.ahead.search_m)
        if ahead is not None:
            self.previous_ahead = ahead_decision(
                ahead, self.previous_ahead,
                lambda d: ahead_target_kmh(d, limit_kmh, ahead.speed_mps * 3.6, ahead.gap_m,
                                           cfg), cfg.ahead)
            decision = self.previous_ahead[0]
        else:
            decision = AheadDecision.SPEED_LIMIT
            self.previous_ahead = None
        d_wpt = first_waypoint_distance_m(kmh, cfg)
        plan = self._plan(e.xy, e.heading, d_wpt)
        cot = CoT(
            light_hazard=light_hazard, light_state=light_state, stop_sign_hazard=sign_hazard,
            collision_hazard=False, collision_actor=CollisionActor.NONE, collision_actor_id=-1,
            junction=nav.junction, junction_distance_m=nav.junction_distance_m,
            command=nav.command,
            ahead_exists=ahead is not None,
            ahead_decision=decision, final_decision=FinalDecision.SPEED_LIMIT,  # set below
            path_class=plan[1], ego_speed_kmh=kmh, speed_limit_kmh=limit_kmh,
            target_speed_kmh=0.0,
            ahead_distance_m=ahead.gap_m if ahead else math.inf,
            ahead_speed_kmh=ahead.speed_mps * 3.6 if ahead else 0.0,
            ahead_rel_speed_kmh=-ahead.closing_mps * 3.6 if ahead else 0.0,
            ahead_ttc_s=ahead.ttc_s if ahead else math.inf,
            waypoints=plan[0], target_point=nav.target_point, near_point=nav.near_point,
            **self._perception(table))
        # collision forecast with the speed the ego would drive without hazards
        _, free_kmh = decide(replace(cot, light_hazard=False, stop_sign_hazard=False), cfg)
        hit = self._forecast(world, table, accel, yaw_rate, free_kmh)
        if hit is not None:
            cot = replace(cot, collision_hazard=True, collision_actor=hit[0],
                          collision_actor_id=hit[1])
        final, target_kmh = decide(cot, cfg)
        cot = replace(cot, final_decision=final, target_speed_kmh=target_kmh)
        self.last_target_kmh = target_kmh
        # control: the first waypoint steers, the target speed drives
        wx, wy = plan[0][0]
        control = pid_control(self.lon, self.lat, target_kmh, kmh, math.atan2(wy, wx),
                              self.steer_scale)
        return control, cot

    # ---- parts ------------------------------------------------------------------------------
    def _yield(self, world, table: ActorTable, accel: np.ndarray, yaw_rate: np.ndarray,
               half_len: float) -> None:
        """Yield to an emergency vehicle (expert.yield_ev): take the first plan it proposes
        whose target lane is free and whose path the collision forecast sees clear (at the
        last target speed, at least `check_kmh`); back on the route once the change back is
        driven."""
        y, v, e = self.yielder, self.view, world.ego
        if y.side == 0 and v is not self.route_view and v.i >= y.change_end:
            self._drive_on(self.route_view, self.route_clearance)
            v = self.view
        half_w = float(self.map.lanes.width[current_lane(world, v)]) / 2
        plans = y.proposals(table, v, half_w, half_len)
        if not plans:
            return
        # the route's lateral position in the ego frame (m, right positive) at the ego
        route_y = float(to_ego(y.route.points[v.i: v.i + 1], e.xy, e.heading)[0, 1])
        for plan in plans:
            if not y.lane_free(table, plan.lateral_m + route_y, half_w, half_len):
                continue
            if self._path_clear(world, table, accel, yaw_rate, plan):
                y.commit(plan)
                return

    def _path_clear(self, world, table: ActorTable, accel: np.ndarray, yaw_rate: np.ndarray,
                    plan: Plan) -> bool:
        """Whether the collision forecast along `plan`'s path sees nothing; if so the ego
        drives it from now on (the dangerous-agent streaks are left as they were)."""
        before = (self.view, self.static_clearance, self.streak)
        # a lower bound of the shifted points' prop clearance (triangle inequality), so that
        # `_props_in_reach` errs towards rolling props out, at no cost
        shift = np.hypot(*(plan.route.points - self.route_view.route.points).T)
        self._drive_on(RouteView(plan.route), np.maximum(self.route_clearance - shift, 0.0))
        hit = self._forecast(world, table, accel, yaw_rate,
                             max(self.last_target_kmh, self.cfg.yield_ev.check_kmh))
        self.streak = before[2]
        if hit is not None:
            self.view, self.static_clearance = before[0], before[1]
        return hit is None

    def _drive_on(self, view: RouteView, clearance: np.ndarray) -> None:
        """Follow `view` (the route or an offset of it, same point indices) from the ego's
        current route point on; `clearance` (M,) m is its prop clearance per point."""
        view.i = self.view.i
        self.view, self.static_clearance = view, clearance

    def _route_lanes(self, ahead_m: float) -> np.ndarray:
        lanes = self.view.route.lanes[self.view.span(ahead_m)]
        _, first = np.unique(lanes, return_index=True)
        return lanes[np.sort(first)]

    def _plan(self, xy: np.ndarray, heading: float, d_wpt: float
              ) -> tuple[np.ndarray, PathClass]:
        """Planned waypoints (10, 2) in the ego frame and the path class of the stretch they
        cover."""
        cfg, v = self.cfg, self.view
        s0 = v.progress_m + d_wpt
        s = s0 + cfg.waypoint_spacing_m * np.arange(cfg.n_waypoints)
        wpts = to_ego(v.points_at(s), xy, heading)
        opts = v.route.options[v.span(d_wpt + cfg.n_waypoints * cfg.waypoint_spacing_m)]
        if ((opts == RoadOption.CHANGELANELEFT) | (opts == RoadOption.CHANGELANERIGHT)).any():
            path = PathClass.LANE_CHANGE
        elif ((opts == RoadOption.LEFT) | (opts == RoadOption.RIGHT)).any():
            path = PathClass.TURN
        else:
            path = PathClass.STRAIGHT
        return wpts, path

    def _motion(self, table: ActorTable) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration (N,) m/s^2 and yaw rate (N,) rad/s of every actor, from its change
        since the last step (zero for actors seen for the first time)."""
        n = len(table)
        accel, yaw = np.zeros(n), np.zeros(n)
        if self._prev is not None:
            pid, ph, pv = self._prev
            k = np.searchsorted(pid, table.id)
            kc = np.minimum(k, len(pid) - 1)
            seen = (k < len(pid)) & (pid[kc] == table.id) if len(pid) else np.zeros(n, bool)
            dh = (table.heading - ph[kc] + np.pi) % (2 * np.pi) - np.pi
            yaw = np.where(seen, dh / self.dt, 0.0)
            accel = np.where(seen, (table.speed - pv[kc]) / self.dt, 0.0)
        order = np.argsort(table.id)
        self._prev = (table.id[order], table.heading[order], table.speed[order])
        return accel, yaw

    def _forecast(self, world, table: ActorTable, accel: np.ndarray, yaw_rate: np.ndarray,
                  target_kmh: float) -> tuple[CollisionActor, int] | None:
        """What the ego is predicted to hit first: (its kind, its id: an actor id, or
        `static_id` of a map prop), None when nothing; updates the dangerous-agent streaks."""
        cfg, e, ecfg = self.cfg, world.ego, self.ego_cfg
        rel = table.xy[1:] - e.xy
        c, s = math.cos(e.heading), math.sin(e.heading)
        ahead_x = rel[:, 0] * c + rel[:, 1] * s
        side_y = -rel[:, 0] * s + rel[:, 1] * c
        near = np.hypot(rel[:, 0], rel[:, 1]) < cfg.forecast_radius_m
        same_dir = np.cos(table.heading[1:] - e.heading) > math.cos(math.radians(45))
        # followers in the ego's own lane are theirs to watch; traffic behind in other lanes
        # stays in the forecast (the ego may be merging or changing into their lane)
        behind = (ahead_x < 0) & same_dir & (np.abs(side_y) < FOLLOWER_LATERAL_M) & (
            table.kind[1:] != ActorKind.PEDESTRIAN)
        rows = 1 + np.flatnonzero(near & ~behind)
        frames = collision_horizon_frames(e.speed * 3.6, cfg)
        # how far the ego can get within the horizon even at full throttle: a thing out of its
        # reach at every frame needs no rollout of the ego
        t = self.dt * np.arange(1, frames + 1)
        ego_reach = e.speed * t + 0.5 * ecfg.accel_max_mps2 * t * t
        ego_radius = 0.5 * math.hypot(ecfg.length_m, ecfg.width_m)
        props = self._props_in_reach(e, float(ego_reach[-1]) + ego_radius)
        if len(rows) == 0 and len(props) == 0:
            self.streak = {}
            return None
        xy, h = roll_actors(table.xy[rows], table.heading[rows], table.speed[rows], accel[rows],
                            yaw_rate[rows], frames, self.dt)
        ids = table.id[rows]
        # the 3 m rule holds for moving dangerous agents: a stopped one only blocks by overlap
        # (otherwise an agent standing within 3 m, e.g. one that stopped for the ego, would
        # hold the ego forever); static props never move, so they only block by overlap
        dangerous = np.array([self.streak.get(int(i), 0) > cfg.dangerous_after_frames
                              for i in ids], bool) & (table.speed[rows] > MOVING_MPS)
        st = self.statics
        n_props = len(props)
        xy = np.concatenate([xy, np.broadcast_to(st.xy[props, None], (n_props, frames, 2))])
        h = np.concatenate([h, np.broadcast_to(st.yaw[props, None], (n_props, frames))])
        length = np.concatenate([table.length[rows], st.length[props]])
        width = np.concatenate([table.width[rows], st.width[props]])
        inflate = np.concatenate([np.where(dangerous, cfg.dangerous_distance_m, 0.0),
                                  np.zeros(n_props)])
        radius = ego_radius + 0.5 * np.hypot(length, width) + inflate
        gap = np.hypot(*(xy - e.xy).transpose(2, 0, 1)) - radius[:, None] - ego_reach[None]
        if (gap > 0).all():
            self.streak = {}
            return None
        ego_xy, ego_h = roll_ego(e, ecfg, self.view, self.lon, self.lat, target_kmh, frames,
                                 self.dt, cfg, self.steer_scale)
        f = predict_collisions(ego_xy, ego_h, ecfg.length_m, ecfg.width_m, xy, h, length, width,
                               inflate)
        n_rows = len(rows)
        self.streak = {int(i): self.streak.get(int(i), 0) + 1 for i in ids[f.hit[:n_rows]]}
        if not f.hit.any():
            return None
        k = int(np.argmin(np.where(f.hit, f.first_hit, np.iinfo(np.int64).max)))
        if k < n_rows:
            return _ACTOR[ActorKind(int(table.kind[rows[k]]))], int(ids[k])
        p = int(props[k - n_rows])
        kind = CollisionActor.VEHICLE if st.parked[p] else CollisionActor.STATIC
        return kind, static_id(p)

    def _props_in_reach(self, e, reach_m: float) -> np.ndarray:
        """Indices of the props the ego could touch within `reach_m` m (none while it keeps to
        a stretch of its route clear of props, see STATIC_MARGIN_M)."""
        v, ecfg = self.view, self.ego_cfg
        i = v.i
        px, py = v.route.points[i]
        offset = math.hypot(e.x - px, e.y - py)
        err = (e.heading - float(v.route.heading[i]) + math.pi) % (2 * math.pi) - math.pi
        half = 0.5 * (ecfg.length_m * abs(math.sin(err)) + ecfg.width_m * abs(math.cos(err)))
        if float(self.static_clearance[v.span(reach_m)].min()) > half + offset + \
                STATIC_MARGIN_M:
            return np.zeros(0, np.int64)
        return self.statics.within(e.xy, reach_m)

    def _perception(self, table: ActorTable) -> dict:
        """Every other actor within the forecast radius, in the ego frame."""
        e_xy, e_h = table.xy[0], float(table.heading[0])
        rel = to_ego(table.xy[1:], e_xy, e_h)
        keep = np.hypot(rel[:, 0], rel[:, 1]) < self.cfg.forecast_radius_m
        rows = 1 + np.flatnonzero(keep)
        return {
            "perception_kind": table.kind[rows].copy(), "perception_position": rel[keep],
            "perception_size": np.stack([table.length[rows], table.width[rows],
                                         table.height[rows]], axis=1),
            "perception_yaw": (table.heading[rows] - e_h + np.pi) % (2 * np.pi) - np.pi,
            "perception_speed": table.speed[rows].copy(),
        }


__all__ = ["Expert"]
