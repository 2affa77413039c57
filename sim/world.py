"""The world: a map with signals, background traffic, pedestrians, scripted actors and the ego,
stepped at a fixed 20 Hz. Every random draw comes from one generator seeded per episode.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from sim.actors import ActorTable, IdSource
from sim.collisions import CollisionDetector, CollisionEvent
from sim.config import DT, WorldConfig, resolve_weather
from sim.corridor import RouteCorridor
from sim.ego import EgoState, ego_step
from sim.map import Map
from sim.maps import build_map
from sim.route import Route
from sim.scripted import Scripted
from sim.sensors.weather import Weather
from sim.signals import Signals
from sim.traffic import Traffic
from sim.types import ActorKind, Controller, LaneKind
from sim.walkers import CROSS, Walkers

MAINTAIN_EVERY = 20  # steps between spawn / despawn passes (1 s)


@lru_cache(maxsize=8)
def _cached_map(name: str, seed: int, params: tuple) -> Map:
    return build_map(name, seed, **dict(params))


def get_map(config: WorldConfig) -> Map:
    """The (immutable, cached) map a config names."""
    return _cached_map(config.map, config.map_seed, tuple(sorted(config.map_params.items())))


class World:
    """One episode of the simulation. Build it, `reset`, then `step` with controls."""

    def __init__(self, config: WorldConfig | None = None):
        config = config or WorldConfig()
        self.config = config
        # for the sensors; `reset` restores the config's, a runner may change it per tick
        self.weather: Weather = resolve_weather(config.weather)
        self.map = get_map(config)
        self.signals = Signals(self.map)
        self.collisions = CollisionDetector(self.map)
        self.traffic = Traffic(self.map, config.traffic)
        self.dt = DT
        reach = (config.ego.length_m - config.ego.width_m) / 2
        self._ego_disc_offsets = np.array([reach, 0.0, -reach])
        self._ego_r = np.full(3, config.ego.width_m / 2 + 0.2)
        self._empty = np.zeros(0)

    def reset(self, seed: int, ego_xy: np.ndarray, ego_heading: float, ego_speed: float = 0.0,
              route: Route | None = None) -> None:
        """Start an episode: the ego at `ego_xy` (2,) m facing `ego_heading` rad, at
        `ego_speed` m/s. With the ego's `route`, background vehicles are spawned and kept in
        its corridor (`WorldConfig.corridor`, sim.corridor) unless that is disabled."""
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.weather = resolve_weather(self.config.weather)
        self.ids = IdSource()
        self.t = 0.0
        self.steps = 0
        self.ego = EgoState(float(ego_xy[0]), float(ego_xy[1]), float(ego_heading),
                            float(ego_speed))
        self.control = (0.0, 0.0, 0.0)
        self.traffic.reset(self.rng, self.ids)
        self.walkers = Walkers(self.map, self.rng, self.ids)
        self.scripted = Scripted(self.ids)
        self.signals.forced[:] = -1
        self.events: list[CollisionEvent] = []
        self.collisions.contacts = set()
        self.ego_lane, self.ego_s = -1, 0.0
        self._project_ego()
        self.light_state = self.signals.state(self.t)
        c = self.config
        self.corridor = (RouteCorridor(self.map, route, c.corridor)
                         if route is not None and c.corridor.enabled else None)
        ego_box = (self.ego.xy[None], np.zeros(1))
        spots, count = self._corridor_spots()
        # the Background Activity's first vehicles stand beside an ego that stands
        self.traffic.spawn(count, self.ego.xy, c.traffic_radius_m, 12.0, ego_box,
                           max_start_mps=self.ego.speed, allowed=spots)
        self.walkers.spawn(c.pedestrians_count, self.ego.xy, c.traffic_radius_m)
        self._table: ActorTable | None = None
        self._table_key: tuple = ()
        self._shape_key: tuple | None = None
        self.events = self._collide()

    # ---- stepping ---------------------------------------------------------------------------
    def step(self, throttle: float, steer: float, brake: float) -> list[CollisionEvent]:
        """Advance one fixed step of 1/20 s. Returns the collisions that started in it. A
        control that is not finite (NaN, inf) raises ValueError and leaves the world as it
        was (it would make the ego state NaN for good)."""
        dt, t = self.dt, self.t
        control = (float(throttle), float(steer), float(brake))
        if not all(math.isfinite(v) for v in control):
            raise ValueError(f"World.step: control (throttle, steer, brake) = {control} must be "
                             f"finite; the world is left at t = {t:.2f} s")
        self.control = control
        self.light_state = self.signals.state(t)
        lane_light = self.signals.lane_state(self.light_state)
        self.ego = ego_step(self.config.ego, self.ego, throttle, steer, brake, dt)
        self._project_ego()
        self.scripted.step(dt, t)
        tr, wk, sc, e = self.traffic, self.walkers, self.scripted, self.ego
        wk.step(dt, self.light_state, np.vstack([tr.xy, e.xy[None]]),
                np.append(tr.heading, e.heading), np.append(tr.v, e.speed))
        tr.step(dt, t, lane_light, self._external(), np.flatnonzero(wk.crosswalk_busy()))
        self.steps += 1
        self.t = self.steps * dt
        if self.steps % MAINTAIN_EVERY == 0:
            c = self.config
            others = np.vstack([e.xy[None], sc.xy])
            spots, count = self._corridor_spots()
            outside = None
            if self.corridor is not None:
                outside = ~self.corridor.inside(tr.lane, tr.s, self.corridor.ego_u, e.speed,
                                                c.corridor.despawn_margin_m)
            tr.maintain(e.xy, count, c.traffic_radius_m, c.spawn_min_dist_m,
                        (others, np.zeros(len(others))), outside, spots)
            wk.maintain(e.xy, c.pedestrians_count, c.traffic_radius_m)
        self._table = None
        self.events = self._collide()
        return self.events

    def quiet_junction(self, junction_id: int) -> None:
        """Clear junction `junction_id` of background traffic and keep it clear (its side
        entries and exits leave the route corridor, `RouteCorridor.quiet`; without a corridor
        nothing changes)."""
        if self.corridor is not None:
            self.corridor.quiet(junction_id)

    def _corridor_spots(self) -> tuple[np.ndarray | None, int]:
        """The traffic's spawn spots (C,) bool inside the route corridor's window around the
        ego and how many vehicles the pool holds (without a corridor: None, every spot, and
        `vehicles_count`). Locates the ego on the corridor (`RouteCorridor.ego_u`)."""
        count = self.config.vehicles_count
        if self.corridor is None:
            return None, count
        tr = self.traffic
        spots = self.corridor.inside(tr.spawn_lane, tr.spawn_s,
                                     self.corridor.locate(self.ego.xy), self.ego.speed)
        return spots, self.corridor.capacity(spots, tr.spawn_lane, count)

    def _collide(self) -> list[CollisionEvent]:
        """Collision events of this step over every actor. Only the pose columns are joined
        each step; ids and sizes are joined again only when the set of actors changed, and the
        full actor table is built only when something touches."""
        tr, wk, sc, e = self.traffic, self.walkers, self.scripted, self.ego
        key = (tr.id, wk.id, sc.id)
        if self._shape_key is None or any(a is not b for a, b in zip(key, self._shape_key,
                                                                    strict=True)):
            c, nt, nw = self.config.ego, len(tr), len(wk.id)
            walker = np.full(nw, 0.5)
            self._cols = (
                np.concatenate([[0], tr.id, wk.id, sc.id]),
                np.concatenate([[c.length_m], tr.length, walker, sc.size[:, 0]]),
                np.concatenate([[c.width_m], tr.width, walker, sc.size[:, 1]]),
                np.concatenate([np.zeros(1 + nt, bool), np.ones(nw, bool),
                                np.zeros(len(sc), bool)]),
                np.concatenate([[0], np.arange(1 + nt + nw, 1 + nt + nw + len(sc))]),
            )
            self._shape_key = key
        ids, length, width, is_walker, free = self._cols
        xy = np.concatenate([e.xy[None], tr.xy, wk.xy, sc.xy])
        heading = np.concatenate([[e.heading], tr.heading, wk.heading, sc.heading])
        return self.collisions.detect(ids, xy, heading, length, width, is_walker, free, self.t,
                                      self.actors)

    def _project_ego(self) -> None:
        e = self.ego
        self.ego_lane, self.ego_s, self.ego_d = self.map.track(
            self.ego_lane, self.ego_s + e.speed * self.dt, e.xy, e.heading)

    def _external(self) -> dict:
        """What traffic must not drive into but does not move: the ego (on its lane, and as a
        free obstacle wherever it is), scripted actors and pedestrians off the sidewalks
        (free obstacles; `swing`: those a standing vehicle waits for when they are right beside
        it, all but scripted vehicles: a car parked beside a standing car does not hold it)."""
        e, w, sc = self.ego, self.walkers, self.scripted
        on_lane = self.ego_lane >= 0 and abs(self.ego_d) < 2.5
        road = np.flatnonzero(w.mode >= CROSS)  # crossing or scripted walkers
        # on a lane outside junctions the ego is already seen as an occupant of that lane
        ego_free = not on_lane or self.map.lanes.junction[self.ego_lane] >= 0 or abs(
            self.ego_d) > 1.0
        # the ego's body as three discs along its length (front, middle, rear)
        ego_z = complex(e.x, e.y) + self._ego_disc_offsets * complex(math.cos(e.heading),
                                                                     math.sin(e.heading))
        z = np.concatenate([ego_z if ego_free else self._empty,
                            sc.xy[:, 0] + 1j * sc.xy[:, 1], w.xy[road, 0] + 1j * w.xy[road, 1]])
        lanes = self._ego_lanes() if on_lane else []
        out = self._pull_out_lane() if on_lane else -1
        return {
            "lane": np.array(lanes, np.int64),
            "s": np.full(len(lanes), self.ego_s),
            "v": np.full(len(lanes), e.speed),
            "half": np.full(len(lanes), self.config.ego.length_m / 2),
            "z": z,
            "r_free": np.concatenate([self._ego_r if ego_free else self._empty,
                                      sc.size[:, 1] / 2, np.full(len(road), 0.3)]),
            "swing": np.concatenate([np.ones(len(ego_z) if ego_free else 0, bool),
                                     sc.kind != ActorKind.VEHICLE, np.ones(len(road), bool)]),
            "let_in": np.array([out] if out >= 0 else [], np.int64),
            "let_in_s": np.array([self.ego_s * self.map.lanes.length[out]
                                  / self.map.lanes.length[self.ego_lane]
                                  - self.config.ego.length_m / 2] if out >= 0 else []),
        }

    def _pull_out_lane(self) -> int:
        """The driving lane a parked ego pulls out into: the nearest same-direction driving lane
        beside its parking lane, towards the road (-1 when the ego is not on a parking lane)."""
        lt = self.map.lanes
        lane = self.ego_lane
        if lt.kind[lane] != LaneKind.PARKING or lt.road[lane] < 0:
            return -1
        group = next((g for g in self.map.roads[int(lt.road[lane])].groups if lane in g), ())
        driving = [x for x in group if lt.kind[x] == LaneKind.DRIVING]
        if not driving:
            return -1
        k = group.index(lane)
        return min(driving, key=lambda x: abs(group.index(x) - k))

    def _ego_lanes(self) -> list[int]:
        """The lanes the ego occupies: its lane, and the same-direction lane beside it once its
        body crosses the line between them (changing lanes), where traffic must see it too."""
        lt = self.map.lanes
        lane = self.ego_lane
        over = abs(self.ego_d) - (lt.width[lane] - self.config.ego.width_m) / 2
        beside = int((lt.right if self.ego_d > 0 else lt.left)[lane])
        return [lane, beside] if over > 0 and beside >= 0 else [lane]

    def script_crossing(self, kind: ActorKind, start_xy: np.ndarray, end_xy: np.ndarray,
                        speed_mps: float, delay_s: float = 0.0) -> int:
        """Make a pedestrian, cyclist or vehicle appear at `start_xy` (2,) m, wait `delay_s` s,
        then move straight to `end_xy` at `speed_mps` and stop there, ignoring every rule (a
        scenario's crossing). Returns its actor id."""
        if kind == ActorKind.PEDESTRIAN:
            aid = self.walkers.script_crossing(np.asarray(start_xy, float),
                                               np.asarray(end_xy, float), speed_mps, delay_s)
        else:
            aid = self.scripted.add(kind, start_xy, end_xy, speed_mps, self.t + delay_s)
        self._table = None
        return aid

    # ---- views ------------------------------------------------------------------------------
    def ego_table(self) -> ActorTable:
        e, c = self.ego, self.config.ego
        return ActorTable(
            id=np.zeros(1, np.int64), kind=np.array([ActorKind.VEHICLE]),
            controller=np.array([Controller.EGO]), xy=e.xy[None], heading=np.array([e.heading]),
            speed=np.array([e.speed]), length=np.array([c.length_m]),
            width=np.array([c.width_m]), height=np.array([c.height_m]),
            lane=np.array([self.ego_lane]), s=np.array([self.ego_s]), role=np.zeros(1, np.int64))

    def actors(self) -> ActorTable:
        """Every actor, the ego first (cached until the next step, or until actors are added or
        removed: every such change replaces an id array, which the cache key holds)."""
        key = (self.traffic.id, self.walkers.id, self.scripted.id)
        if self._table is None or any(a is not b for a, b in zip(key, self._table_key,
                                                                 strict=True)):
            self._table_key = key
            self._table = ActorTable.concat([self.ego_table(), self.traffic.table(),
                                             self.walkers.table(), self.scripted.table()])
        return self._table
