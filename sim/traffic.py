"""Background traffic: vehicles and cyclists that follow lanes, vectorised over actors.

Each actor sits on a lane at arc length `s` with a lateral offset `d` (used while changing lanes)
and carries the next `K` lanes it will drive (`path`). Per step, for all actors at once:
- leaders: every lane-bound occupant (traffic, the ego, scenario actors, busy crosswalks) is
  sorted by (lane, s); an actor's leader is the next occupant on its lane or on the first lane
  of its path that holds one;
- hold points: an actor stops at the stop line of a junction entry until the junction grants it
  passage: red lights hold it (yellow too unless it cannot stop comfortably), stop signs hold it
  until it has stopped; the grant requires every conflicting connector (a truck-sized swept box
  test at map build, a car-sized one between two cars) to be clear, the exit to have room and
  no higher-ranked vehicle to be due within `yield_time_s`; ranks: straight before permissive
  left, major road before minor, first stopped first served at all-way stops, and anyone who
  waited `patience_s` goes first;
- near the start of a connector an occupant also stands on its sibling connectors (those
  leaving the same entry lane), so followers keep their distance until the paths diverge;
- free obstacles (pedestrians on the road, the ego off its lane or in a junction) stop an actor
  when they are in the box ahead of it, or right beside it (within `SWING_M` of its body)
  while it stands;
- letting a parked ego out: on the driving lane it pulls out into, a follower that can still
  stop comfortably (v^2 <= 2 b gap) stops behind the ego's position as behind a car of its own
  lane, so a queue does not close up beside a parked ego (CARLA's ParkingExit keeps the lane
  beside the spot clear); followers already beside it, or too fast to stop, drive on;
- speed: the Intelligent Driver Model towards the leader or the hold point, with desired speed
  capped by the speed limit, the lane's curvature and, ahead of time, the next lane's limit;
- lane changes on multi-lane roads when a slower leader blocks and the target gaps are safe,
  and forced ones off merge lanes that end; the actor slides across at `lat_speed_mps` (at most
  `lat_per_forward` x its speed: a standing car does not slide).
Python loops run only over the few actors that cross into a new lane or ask for a junction.

Two rules copy the leaderboard's Background Activity (BA, scenario_runner's
background_manager.py), whose vehicles the min-speed criterion compares the ego with:
- BA caps the desired speed of each of its vehicles at 90 km/h (`_set_actors_speed`); spawned
  vehicles here draw theirs as a share of their lane's limit and take the same cap
  (`max_speed_mps`), so on roads above 90 km/h they drive slower than the limit.
- BA spawns its first vehicles standing (the leaderboard starts the ego standing too); a
  caller may cap the start speed of spawned vehicles (`spawn(max_start_mps=...)`, which
  `World.reset` sets to the ego's start speed).
- BA keeps its vehicles along the ego's route only; in a route run the world spawns and keeps
  these vehicles in the route's corridor (sim.corridor, `WorldConfig.corridor`: `spawn(
  allowed=...)` and `maintain(outside=..., allowed=...)`), else in a radius of the ego.
Where ours differs (not modelled): BA holds the vehicles ahead near the ego (their desired
speed falls to zero between 30 and 45 m + 1.7 s x ego speed ahead), drives every vehicle at a
share of the ego's speed limit and spawns source vehicles standing; ours drives each vehicle
at a share of its own lane's limit.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from sim.actors import ActorTable, IdSource
from sim.map import Map
from sim.map_builder import CAR_FOOTPRINT_M
from sim.types import BACKGROUND_ROLES, ActorKind, Controller, LaneKind, LightState, Role

K = 3  # lanes of look-ahead path
RED, YELLOW = int(LightState.RED), int(LightState.YELLOW)
SPLIT_M = 10.0  # how far sibling connectors stay too close to ignore each other (m)
MAX_SIBLINGS = 4
TRUCK_MIN_LIMIT_MPS = 60 / 3.6
PATIENCE_RANK = 10  # added to the rank of a vehicle that ran out of patience
FULL_STOP_MPS = 0.1  # a stop at a stop sign counts below this speed (the leaderboard's)
FAR = 1e4
SWING_M = 1.0  # a standing vehicle waits for free obstacles this close to its body (m)
CAR_HALF_M = CAR_FOOTPRINT_M[0] / 2  # longer vehicles use the truck conflict matrix


@dataclass(frozen=True)
class TrafficConfig:
    """IDM and behaviour constants (SI units)."""

    accel_mps2: float = 1.6  # IDM maximum acceleration
    comfort_decel_mps2: float = 2.5  # IDM comfortable deceleration
    max_decel_mps2: float = 8.0
    headway_s: float = 1.2
    min_gap_m: float = 2.0
    speed_factor: tuple[float, float] = (0.85, 1.05)  # desired speed / limit
    bike_speed_mps: tuple[float, float] = (3.5, 5.5)
    lateral_accel_mps2: float = 2.5  # sets curve speeds: v = sqrt(a_lat * radius)
    request_time_s: float = 3.5  # ask a junction for passage this long before the stop line
    request_min_m: float = 12.0
    yield_time_s: float = 6.0  # lower-ranked movements wait for traffic this close in time
    patience_s: float = 10.0  # after waiting this long at its line a vehicle goes first
    lat_speed_mps: float = 1.0  # lateral speed while changing lanes, at most
    lat_per_forward: float = 1.0  # lateral m per forward m at most: below 1 m/s the slide
    # slows with the speed, and a standing car does not slide (a change pauses in a queue)
    lane_change_every_s: float = 4.0
    truck_share: float = 0.08
    max_speed_mps: float = 90 / 3.6  # the Background Activity's cap (module docstring)


class Traffic:
    """All lane-following actors. T rows; every array is (T,) unless noted."""

    def __init__(self, world_map: Map, config: TrafficConfig = TrafficConfig()):
        """Per-map lane facts are computed here once; `reset` starts an episode."""
        self.map = world_map
        self.cfg = config
        lt = world_map.lanes
        self.lt = lt
        L = len(lt)
        self.is_conn = lt.junction >= 0
        # speed each lane allows: limit and curvature
        curv = np.zeros(L)
        for i in range(L):
            h = lt.point_heading[lt.start[i]: lt.start[i] + lt.count[i]]
            if len(h) > 2:
                dh = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi) / lt.spacing[i]
                curv[i] = np.convolve(dh, np.ones(3) / 3, "same").max()
        self.lane_vmax = np.minimum(lt.speed_limit, np.sqrt(config.lateral_accel_mps2 /
                                                            np.maximum(curv, 1e-4)))
        nsucc = (lt.successors >= 0).sum(axis=1)
        neighbour_goes_on = np.zeros(L, bool)
        for side in (lt.left, lt.right):
            ok = side >= 0
            neighbour_goes_on[ok] |= nsucc[side[ok]] > 0
        self.must_merge = (nsucc == 0) & neighbour_goes_on
        self.hold_s = np.where(np.isnan(lt.hold_s), FAR, lt.hold_s)
        self.has_hold = ~np.isnan(lt.hold_s)
        # arrays over lanes padded with one "no lane" entry (index L) that paths use as filler
        self.pad = L
        # cyclists on car lanes ride this far right of the lane centre (m)
        self.bike_edge = np.where(lt.kind == LaneKind.DRIVING, lt.width / 2 - 0.8, 0.0)
        self.is_conn_pad = np.append(self.is_conn, False)
        self._sentinel = np.array([[L], [np.inf], [0.0], [0.0]])
        # siblings[i]: the other connectors leaving the entry lane of connector i (-1 padded)
        self.siblings = -np.ones((L, MAX_SIBLINGS), np.int64)
        for i in np.flatnonzero(self.is_conn):
            src = lt.predecessors[i, 0]
            sib = [c for c in lt.successors[src] if c >= 0 and c != i][:MAX_SIBLINGS]
            self.siblings[i, :len(sib)] = sib
        self.has_stop_sign = lt.stop_sign >= 0
        self.idm_k = 1.0 / (2 * np.sqrt(config.accel_mps2 * config.comfort_decel_mps2))
        self.len_pad = np.append(lt.length, FAR)
        self.vmax2_pad = np.append(self.lane_vmax ** 2, FAR)
        self.two_b = 2 * config.comfort_decel_mps2
        self.wall_s = np.append(np.where(self.must_merge, lt.length, FAR), FAR)
        cw = [c.lanes for c in world_map.crosswalks]
        rows = np.concatenate(cw) if cw else np.zeros((0, 3))
        # a busy crosswalk is a standing obstacle just past the stop line, before the stripes
        cw_s = np.maximum(rows[:, 1] - 0.3, 0.0)
        self.cw_occ = np.stack((rows[:, 0], cw_s, np.zeros(len(rows)), np.zeros(len(rows))))
        bounds = np.cumsum([0] + [len(c) for c in cw])
        self.cw_blocks = [self.cw_occ[:, a:b] for a, b in itertools.pairwise(bounds)]
        spawn_ok = (lt.junction < 0) & (lt.kind != LaneKind.PARKING) & (lt.length > 25) & ~(
            self.must_merge)
        pts_lane = np.repeat(np.arange(L), lt.count)
        pts_s = (np.arange(len(pts_lane)) - lt.start[pts_lane]) * lt.spacing[pts_lane]
        keep = spawn_ok[pts_lane] & (pts_s > 8) & (pts_s < lt.length[pts_lane] - 15)
        self.spawn_lane = pts_lane[keep]
        self.spawn_s = pts_s[keep]
        self.spawn_xy = lt.points[keep]

    def reset(self, rng: np.random.Generator, ids: IdSource) -> None:
        """Start an episode with no actors, drawing from `rng` and taking ids from `ids`."""
        self.rng = rng
        self.ids = ids
        self._alloc(0)

    # ---- state ------------------------------------------------------------------------------
    def _alloc(self, n: int) -> None:
        self.id = np.zeros(n, np.int64)
        self.kind = np.zeros(n, np.int64)
        self.role = np.zeros(n, np.int64)
        self.lane = np.zeros(n, np.int64)
        self.s = np.zeros(n)
        self.d = np.zeros(n)
        self.v = np.zeros(n)
        self.acc = np.zeros(n)
        self.v_des = np.zeros(n)
        self.length = np.zeros(n)
        self.width = np.zeros(n)
        self.height = np.zeros(n)
        self.path = np.zeros((n, K), np.int64)
        self.granted = np.zeros(n, bool)
        self.stopped = np.zeros(n, bool)
        self.wait_since = np.full(n, np.inf)
        self.lc_from = -np.ones(n, np.int64)
        self.half = np.zeros(n)
        self.half_w_margin = np.zeros(n)
        self.z = np.zeros(n, complex)
        self.xy = self.z.view(np.float64).reshape(-1, 2)
        self.heading = np.zeros(n)
        self.is_bike = np.zeros(n, bool)
        self.unit_conj = np.ones(n, complex)
        self.n_sliding = 0
        self._n_bikes = 0
        self._tick = 0
        self._refresh_lanes()

    _COLUMNS = ("id", "kind", "role", "lane", "s", "d", "v", "acc", "v_des", "length", "width",
                "height", "path", "granted", "stopped", "wait_since", "lc_from", "half",
                "half_w_margin", "z", "unit_conj", "heading")
    # per-actor copies of facts about its lane and path, refreshed when lanes change
    _LANE_COLUMNS = ("lane_len", "wall", "hold", "entry", "stop_sign", "vcap", "len_p1",
                     "vmax2_p1")

    def __len__(self) -> int:
        return len(self.id)

    def _keep(self, mask: np.ndarray | slice) -> None:
        for k in self._COLUMNS:
            setattr(self, k, getattr(self, k)[mask])
        self._refresh_lanes()
        self.n_sliding = int(np.count_nonzero(self.d))
        self.is_bike = self.kind == ActorKind.BICYCLE
        self._n_bikes = int(np.count_nonzero(self.is_bike))
        self.xy = self.z.view(np.float64).reshape(-1, 2)

    def _append(self, cols: dict) -> None:
        for k in self._COLUMNS:
            setattr(self, k, np.concatenate([getattr(self, k), cols[k]]))
        self._keep(slice(None))

    def _refresh_lanes(self) -> None:
        """Recompute the per-actor lane columns (after spawns, despawns, lane changes)."""
        lane, p1 = self.lane, self.path[:, 1]
        self.lane_len = self.lt.length[lane]
        self.wall = self.wall_s[lane]
        self.hold = self.hold_s[lane]
        self.entry = self.has_hold[lane] & (p1 < self.pad)
        self.stop_sign = self.has_stop_sign[lane]
        self.vcap = np.minimum(self.lane_vmax[lane], self.v_des)
        self.len_p1 = self.len_pad[p1]
        self.vmax2_p1 = self.vmax2_pad[p1]

    def remove(self, ids: np.ndarray) -> None:
        """Despawn actors by id."""
        self._keep(~np.isin(self.id, ids))

    def table(self) -> ActorTable:
        n = len(self)
        return ActorTable(id=self.id, kind=self.kind, controller=np.full(n, Controller.TRAFFIC),
                          xy=self.xy, heading=self.heading, speed=self.v, length=self.length,
                          width=self.width, height=self.height, lane=self.lane, s=self.s,
                          role=self.role)

    # ---- spawning ---------------------------------------------------------------------------
    def spawn(self, n: int, center: np.ndarray | None = None, radius_m: float = np.inf,
              min_dist_m: float = 0.0, occupants: tuple[np.ndarray, np.ndarray] | None = None,
              max_start_mps: float = np.inf, allowed: np.ndarray | None = None
              ) -> np.ndarray:
        """Spawn up to `n` actors on free lane spots between `min_dist_m` and `radius_m` from
        `center` (anywhere when None), and only on the spots `allowed` ((C,) bool over the
        candidate spots `spawn_lane` / `spawn_s`) when given (a route corridor, sim.corridor).
        `occupants` (xy (M, 2), lane-free) are other actors to keep clear of. Desired speeds:
        `speed_factor` times the lane's limit, at most `max_speed_mps` (cyclists:
        `bike_speed_mps`); they start at 70 % of it (at most the lane's curve speed), but not
        above `max_start_mps` (m/s). Returns the new ids."""
        if n <= 0 or len(self.spawn_lane) == 0:
            return np.zeros(0, np.int64)
        cand = np.arange(len(self.spawn_lane))
        if allowed is not None:
            cand = cand[allowed]
        if center is not None:
            dist = np.linalg.norm(self.spawn_xy[cand] - center, axis=1)
            cand = cand[(dist <= radius_m) & (dist >= min_dist_m)]
        if len(cand) == 0:
            return np.zeros(0, np.int64)
        order = self.rng.permutation(cand)[: 8 * n]
        taken_xy = [self.xy] + ([occupants[0]] if occupants is not None else [])
        taken = np.concatenate(taken_xy) if taken_xy else np.zeros((0, 2))
        chosen: list[int] = []
        for c in order:
            p = self.spawn_xy[c]
            if len(taken) and np.min(np.sum((taken - p) ** 2, axis=1)) < 18.0 ** 2:
                continue
            chosen.append(int(c))
            taken = np.vstack([taken, p])
            if len(chosen) == n:
                break
        if not chosen:
            return np.zeros(0, np.int64)
        idx = np.asarray(chosen)
        m = len(idx)
        lane = self.spawn_lane[idx]
        bike_lane = self.lt.kind[lane] == LaneKind.BIKE
        kind = np.where(bike_lane, ActorKind.BICYCLE, ActorKind.VEHICLE)
        # trucks keep to fast roads: their swept path does not fit tight town corners
        truck = (~bike_lane) & (self.rng.random(m) < self.cfg.truck_share) & (
            self.lt.speed_limit[lane] >= TRUCK_MIN_LIMIT_MPS)
        length = np.where(bike_lane, 1.8, np.where(truck, 8.0, self.rng.uniform(4.2, 5.0, m)))
        width = np.where(bike_lane, 0.7, np.where(truck, 2.5, self.rng.uniform(1.8, 2.0, m)))
        height = np.where(bike_lane, 1.7, np.where(truck, 3.4, self.rng.uniform(1.4, 1.7, m)))
        f = self.rng.uniform(*self.cfg.speed_factor, m)
        v_des = np.where(bike_lane, self.rng.uniform(*self.cfg.bike_speed_mps, m),
                         np.minimum(f * self.lt.speed_limit[lane], self.cfg.max_speed_mps))
        v = np.minimum(0.7 * np.minimum(v_des, self.lane_vmax[lane]), max_start_mps)
        ids = self.ids.take(m)
        cols = dict(id=ids, kind=kind.astype(np.int64),
                    role=np.where(truck, Role.TRUCK, Role.BACKGROUND),
                    lane=lane, s=self.spawn_s[idx], d=np.zeros(m), v=v, acc=np.zeros(m),
                    v_des=v_des,
                    length=length, width=width, height=height,
                    path=np.full((m, K), self.pad, np.int64),
                    granted=np.zeros(m, bool), stopped=np.zeros(m, bool),
                    wait_since=np.full(m, np.inf), lc_from=-np.ones(m, np.int64),
                    half=length / 2, half_w_margin=width / 2 + 0.4, z=np.zeros(m, complex),
                    unit_conj=np.ones(m, complex), heading=np.zeros(m))
        cols["path"][:, 0] = lane
        for r in range(m):
            self._extend(cols["path"][r], int(cols["kind"][r]))
        self._append(cols)
        self._update_pose()
        return ids

    def place(self, path: list[int], s: float, v: float, v_des: float | None = None,
              kind: ActorKind = ActorKind.VEHICLE, role: int = Role.BACKGROUND, length: float = 4.6,
              width: float = 1.9, d: float = 0.0, granted: bool = False) -> int:
        """Add one actor on lane `path[0]` at centre arc length `s` (m), speed `v` (m/s), with
        the next lanes fixed to `path[1:]` (up to K lanes; the rest is filled at random).

        v_des: desired speed (m/s, default the lane's limit); role: 0 background, 1 scenario
        actor, 2 emergency, 3 truck (roles 1 and 2 are never despawned by `maintain`);
        length / width (m; cyclists are always 1.8 x 0.7); d: initial lateral offset (m, right
        positive) that the actor slides out of at `lat_speed_mps` as in a lane change (a
        cut-in); granted: passage through the junction ahead is already given, so the actor
        ignores its light or stop sign there (a red-light runner). Returns its id.
        """
        lane = int(path[0])
        if v_des is None:
            v_des = float(self.lt.speed_limit[lane])
        row = np.full(K, self.pad, np.int64)
        row[: min(K, len(path))] = path[:K]
        if kind == ActorKind.BICYCLE:
            length, width = 1.8, 0.7
        aid = self.ids.take(1)
        one = np.ones(1)
        cols = dict(id=aid, kind=np.array([int(kind)]), role=np.array([int(role)]),
                    lane=np.array([lane]), s=one * s, d=one * d, v=one * v, acc=np.zeros(1),
                    v_des=one * v_des, length=one * length, width=one * width,
                    height=one * (1.7 if kind == ActorKind.BICYCLE else 1.5), path=row[None],
                    granted=np.array([bool(granted)]), stopped=np.zeros(1, bool),
                    wait_since=np.full(1, np.inf), lc_from=-np.ones(1, np.int64),
                    half=one * length / 2, half_w_margin=one * (width / 2 + 0.4),
                    z=np.zeros(1, complex), unit_conj=np.ones(1, complex), heading=np.zeros(1))
        self._extend(cols["path"][0], int(kind))
        self._append(cols)
        self._update_pose()
        return int(aid[0])

    def override(self, aid: int, *, v: float | None = None, s: float | None = None,
                 d: float | None = None) -> bool:
        """Scenario control of one actor for this step: set its speed (m/s), its arc length on
        its lane (m) or its lateral offset from the lane centre (m, right positive; it slides
        back at `lat_speed_mps` as after a lane change). The traffic model carries on from
        there, so call every step while the override should hold. False when it is gone."""
        rows = np.flatnonzero(self.id == aid)
        if len(rows) == 0:
            return False
        r = int(rows[0])
        if v is not None:
            self.v[r] = v
        if s is not None:
            self.s[r] = s
        if d is not None:
            self.d[r] = d
            self.n_sliding = max(self.n_sliding, 1)
        return True

    def set_desired_speed(self, aid: int, v_des: float) -> bool:
        """Set one actor's desired speed (m/s) from now on (a scenario hands an actor it held
        back to normal driving). False when it is gone."""
        rows = np.flatnonzero(self.id == aid)
        if len(rows) == 0:
            return False
        r = int(rows[0])
        self.v_des[r] = v_des
        self.vcap[r] = min(float(self.lane_vmax[self.lane[r]]), v_des)
        return True

    def maintain(self, center: np.ndarray, count: int, radius_m: float, min_dist_m: float,
                 occupants: tuple[np.ndarray, np.ndarray] | None = None,
                 outside: np.ndarray | None = None, allowed: np.ndarray | None = None) -> None:
        """Despawn actors (role 0 or 3) beyond `radius_m` of `center` or flagged `outside`
        ((T,) bool: off a route corridor); spawn up to `count` (on the `allowed` spots, as
        `spawn`)."""
        far = np.sum((self.xy - center) ** 2, axis=1) > radius_m ** 2
        if outside is not None:
            far |= outside
        far &= np.isin(self.role, BACKGROUND_ROLES)
        if far.any():
            self._keep(~far)
        if len(self) < count:
            self.spawn(count - len(self), center, radius_m, min_dist_m, occupants,
                       allowed=allowed)

    def _extend(self, row: np.ndarray, kind: int) -> None:
        """Fill the -1 tail of a path row with random successors (cyclists prefer bike lanes)."""
        succ, lk = self.lt.successors, self.lt.kind
        for k in range(1, K):
            if row[k] != self.pad:
                continue
            prev = row[k - 1]
            if prev == self.pad:
                return
            opts = succ[prev][succ[prev] >= 0]
            if kind == ActorKind.BICYCLE:
                bikes = opts[lk[opts] == LaneKind.BIKE]
                opts = bikes if len(bikes) else opts[lk[opts] != LaneKind.PARKING]
            else:
                opts = opts[lk[opts] == LaneKind.DRIVING]
            if len(opts) == 0:
                return
            row[k] = opts[self.rng.integers(len(opts))] if len(opts) > 1 else opts[0]

    # ---- step -------------------------------------------------------------------------------
    def step(self, dt: float, t: float, lane_light: np.ndarray, ext: dict,
             busy_crosswalks: np.ndarray) -> None:
        """Advance all actors by dt (s) at time t.

        lane_light: (L,) LightState per lane. ext: what traffic must not hit but does not move:
        lane-bound occupants `lane`, `s`, `v`, `half` (M,) (the ego, scenario vehicles) and free
        obstacles `z` (Q,) complex positions x + iy with radii `r_free` (Q,) m (pedestrians,
        the ego wherever it is) and `swing` (Q,) bool (those that hold a standing vehicle from
        beside it); `let_in`, `let_in_s` (P,) (P <= 1): the driving lane a parked ego pulls out
        into and the arc length of the ego's rear on it (m).
        busy_crosswalks: ids of crosswalks with someone on them.
        """
        n = len(self)
        if n == 0:
            return
        cfg = self.cfg
        half, lane0, s0, v = self.half, self.lane, self.s, self.v
        to_end = self.lane_len - s0
        # ---- occupancy: every lane-bound thing sorted by (lane, s) ----
        # rows: lane, s, half length, speed; columns: occupants
        own = np.stack((lane0.astype(np.float64), s0, half, v))
        parts = [own, self._sentinel]
        if self.n_sliding:
            g = np.flatnonzero(self.lc_from >= 0)
            ghost = own[:, g]
            ghost[0] = self.lc_from[g]
            parts.append(ghost)
        if len(ext["lane"]):
            parts.append(np.stack((ext["lane"].astype(np.float64), ext["s"], ext["half"],
                                   ext["v"])))
        parts.extend(self.cw_blocks[c] for c in busy_crosswalks.tolist())
        occ = np.concatenate(parts, axis=1)
        # near the start of a connector an occupant also blocks the connectors that leave the
        # same entry lane: the paths have not yet diverged
        lane_i = occ[0].astype(np.int64)
        near = np.flatnonzero(self.is_conn_pad[lane_i] & (occ[1] < SPLIT_M))
        if len(near):
            sib = self.siblings[lane_i[near]]
            r, k = np.nonzero(sib >= 0)
            ghost = occ[:, near[r]]
            ghost[0] = sib[r, k]
            occ = np.concatenate([occ, ghost], axis=1)
            lane_i = occ[0].astype(np.int64)
        order = np.argsort(occ[0] * FAR + occ[1], kind="stable")
        srt = occ[:, order]
        s_lane = lane_i[order]  # the sentinel (lane L, s infinite) sorts last
        s_rear = srt[1] - srt[2]
        s_v = srt[3]
        occ_lane, occ_s = lane_i, occ[1]
        # first occupant per lane (merge lanes end in a wall; index L pads paths)
        head = np.flatnonzero(s_lane[1:] != s_lane[:-1]) + 1
        head = np.concatenate([[0], head[:-1]])  # drop the sentinel's own head
        first_rear = self.wall_s.copy()
        first_v = np.zeros(self.pad + 1)
        hl = s_lane[head]
        first_rear[hl] = np.minimum(s_rear[head], first_rear[hl])
        first_v[hl] = np.where(first_rear[hl] < self.wall_s[hl], s_v[head], 0.0)
        # leader on the own lane: the next entry in sorted order, if on the same lane
        rank = np.empty(len(order), np.int64)
        rank[order] = np.arange(len(order))
        nxt = rank[:n] + 1
        same = s_lane[nxt] == lane0
        nxt_c = np.minimum(nxt, len(order) - 1)
        front = s0 + half
        gap = np.where(same, s_rear[nxt_c], self.wall) - front
        v_lead = np.where(same, s_v[nxt_c], 0.0)
        # while sliding across, the old lane's leader still counts
        if self.n_sliding:
            g = np.flatnonzero((self.lc_from >= 0) & (np.abs(self.d) > 0.9))
            if len(g):
                okey = np.append(occ_lane[order] * FAR + occ_s[order], np.inf)
                pos = np.searchsorted(okey, self.lc_from[g] * FAR + s0[g], side="right")
                hit = s_lane[pos] == self.lc_from[g]
                og = np.where(hit, s_rear[np.minimum(pos, len(order) - 1)] - front[g], FAR)
                closer = og < gap[g]
                gap[g] = np.where(closer, og, gap[g])
                v_lead[g] = np.where(closer, s_v[np.minimum(pos, len(order) - 1)], v_lead[g])
        # else the first occupant on the next two lanes of the path
        p1, p2 = self.path[:, 1], self.path[:, 2]
        rem = to_end - half  # from the front to the end of the lane
        c1 = rem + first_rear[p1]
        c2 = rem + self.len_p1 + first_rear[p2]
        use = ~same & (np.minimum(c1, c2) < gap)
        gap = np.where(use, np.minimum(c1, c2), gap)
        v_lead = np.where(use, np.where(c1 <= c2, first_v[p1], first_v[p2]), v_lead)
        # ---- free obstacles straight ahead (pedestrians, the ego off its lane) ----
        zq = ext["z"]
        if len(zq):
            rel = (zq[None, :] - self.z[:, None]) * self.unit_conj[:, None]
            reach = (np.maximum(6.0, 1.6 * v) + half)[:, None]
            hit = (rel.real > 0) & (rel.real < reach) & (
                np.abs(rel.imag) < self.half_w_margin[:, None] + ext["r_free"][None])
            # a standing vehicle does not move off while anyone is right beside it: on a tight
            # turn its body would swing into them; someone standing further than `SWING_M`
            # off its side (a pedestrian who crossed and stays on the kerb) does not hold it,
            # nor does a parked scenario car (not `swing`: the car ahead of a parked ego, as
            # ParkingExit places it, stood beside the parked cars for good)
            r = ext["r_free"][None]
            hit |= ((v < 1.0)[:, None] & ext["swing"][None]
                    & (np.abs(rel.real) < (half + SWING_M)[:, None] + r)
                    & (np.abs(rel.imag) < (self.half_w_margin + SWING_M)[:, None] + r))
            if hit.any():
                gf = np.where(hit, rel.real - ext["r_free"][None], FAR).min(axis=1) - half
                closer = gf < gap
                gap = np.where(closer, gf, gap)
                v_lead = np.where(closer, 0.0, v_lead)
        # ---- letting a parked ego in: a follower that can still stop comfortably keeps
        # the space beside it clear (it stops behind it as behind a car on its own lane) ----
        for ln, rear in zip(ext["let_in"].tolist(), ext["let_in_s"].tolist(), strict=True):
            g_in = rear - front
            polite = (lane0 == ln) & (g_in > 0) & (g_in < gap) & (
                v * v <= self.two_b * g_in)
            gap = np.where(polite, g_in, gap)
            v_lead = np.where(polite, 0.0, v_lead)
        # ---- hold points and junction grants ----
        entering = self.entry & ~self.granted
        hold_gap = self.hold - front
        at_line = entering & (hold_gap < 2.5) & (v < FULL_STOP_MPS)
        self.wait_since = np.where(at_line & ~self.stopped, t, self.wait_since)
        self.stopped |= at_line
        light = lane_light[lane0]
        may_go = (light != RED) & ((light != YELLOW) | (v * v > self.two_b * hold_gap))
        may_go &= ~self.stop_sign | self.stopped
        ask = entering & may_go & (hold_gap < np.maximum(cfg.request_time_s * v,
                                                           cfg.request_min_m))
        ask &= gap >= hold_gap - 0.5  # first in line
        ask_rows = np.flatnonzero(ask)
        if len(ask_rows):
            self._grant(ask_rows, occ_lane, occ[2], first_rear, may_go, t)
        hold = entering & ~self.granted & (hold_gap < gap)
        gap = np.where(hold, hold_gap, gap)
        v_lead = np.where(hold, 0.0, v_lead)
        # ---- speed: IDM towards the leader, desired speed capped ahead of slower lanes ----
        v0 = np.minimum(self.vcap, np.sqrt(self.vmax2_p1 + self.two_b * np.maximum(rem, 0.0)))
        v0 = np.maximum(v0, 0.5)
        s_star = cfg.min_gap_m + np.maximum(0.0, v * (cfg.headway_s + (v - v_lead) * self.idm_k))
        acc = cfg.accel_mps2 * (1 - (v / v0) ** 4 - (s_star / np.maximum(gap, 0.05)) ** 2)
        acc = np.maximum(np.minimum(acc, cfg.accel_mps2), -cfg.max_decel_mps2)
        v_new = np.maximum(v + acc * dt, 0.0)
        self.s = s0 + 0.5 * (v + v_new) * dt
        self.acc = (v_new - v) * (1.0 / dt)
        self.v = v_new
        # ---- lateral slide of lane changes ----
        if self.n_sliding:
            step = self._lat_speed() * dt
            self.d = np.where(np.abs(self.d) <= step, 0.0, self.d - np.sign(self.d) * step)
            self.lc_from = np.where(self.d == 0.0, -1, self.lc_from)
            self.n_sliding = int(np.count_nonzero(self.d))
        # ---- lane transitions, lane changes ----
        over = np.flatnonzero(self.s > self.lane_len)
        if len(over):
            self._advance(over)
            self._refresh_lanes()
        self._tick += 1
        if self._tick % max(1, round(cfg.lane_change_every_s / dt)) == 0 and len(self) == n:
            self._lane_changes(gap, v_lead, s_lane, s_rear, occ_s[order], s_v)
        self._update_pose()

    def _grant(self, ask: np.ndarray, occ_lane: np.ndarray, occ_half: np.ndarray,
               first_rear: np.ndarray, may_go: np.ndarray, t: float) -> None:
        """Give junction passage to requesters whose movement is clear, best rank first.

        Clear: no conflicting connector holds an occupant or a grant, the exit lane has room
        for the vehicle, and no higher-ranked vehicle allowed to go (`may_go` (T,)) will reach
        a conflicting connector within `yield_time_s`. Two movements conflict by the truck
        matrix (`LaneTable.conflict`) when either vehicle is longer than a car (`occ_half`:
        half lengths m of the occupants `occ_lane`), by the car one (`conflict_car`) otherwise:
        a car turning right beside a car going straight leaves it room. A vehicle that has
        waited at its line longer than `patience_s` outranks everyone (major-road traffic lets
        it in, so a busy road cannot starve a side road). Requesters are served by rank, then
        by how long they waited; each grant blocks the later requesters it conflicts with, and
        so does a requester that ran out of patience but is not clear yet: it reserves its
        movement, so that the conflicting flow is held at its line until the junction has
        cleared for it (otherwise a steady flow, each vehicle asking before the last has left,
        would hold it forever).
        """
        lt = self.lt
        conn = self.path[ask, 1]
        long_ask = self.half[ask] > CAR_HALF_M
        # own[i]: the connectors movement i conflicts with when the other vehicle is a car;
        # against a longer one the truck matrix applies (truck rows are a superset)
        own = lt.conflict_car[conn]
        if long_ask.any():
            own = np.where(long_ask[:, None], lt.conflict[conn], own)
        taken = np.zeros(self.pad + 1, bool)
        taken_long = np.zeros(self.pad + 1, bool)
        on_conn = self.is_conn_pad[occ_lane]
        taken[occ_lane[on_conn]] = True
        taken_long[occ_lane[on_conn & (occ_half > CAR_HALF_M)]] = True
        taken[self.path[self.granted, 1]] = True
        taken_long[self.path[self.granted & (self.half > CAR_HALF_M), 1]] = True
        free = ~(own & taken[:-1]).any(axis=1)
        if taken_long[:-1].any():
            free &= ~(lt.conflict[conn] & taken_long[:-1]).any(axis=1)
        free &= first_rear[self.path[ask, 2]] >= self.length[ask] + 3.0
        # a movement also waits for higher-ranked traffic that will reach a conflicting
        # connector before it could clear the junction (a minor road yields to the major one)
        coming = np.flatnonzero(self.entry & ~self.granted & may_go & (
            self.hold - self.s - self.half < self.cfg.yield_time_s * np.maximum(self.v, 0.5)))
        rank = lt.priority[conn] + np.where(t - self.wait_since[ask] > self.cfg.patience_s,
                                            PATIENCE_RANK, 0)
        if len(coming) and free.any():
            c_conn = self.path[coming, 1]
            pair = own[:, c_conn]
            c_long = self.half[coming] > CAR_HALF_M
            if c_long.any():
                pair[:, c_long] = lt.conflict[np.ix_(conn, c_conn[c_long])]
            outranked = lt.priority[c_conn][None, :] > rank[:, None]
            free &= ~(pair & outranked).any(axis=1)
        patient = rank >= PATIENCE_RANK
        if not (free | patient).any():
            return
        order = np.lexsort((self.wait_since[ask], -rank))
        blocking: list[int] = []  # connectors granted or reserved in this round
        blocking_long: list[int] = []  # those of them driven by vehicles longer than a car
        for r in order.tolist():
            c = conn[r]
            if blocking and (own[r, blocking].any() or (
                    blocking_long and lt.conflict[c, blocking_long].any())):
                continue
            if free[r] or patient[r]:
                blocking.append(c)
                if long_ask[r]:
                    blocking_long.append(c)
            if free[r]:
                self.granted[ask[r]] = True

    def _advance(self, rows: np.ndarray) -> None:
        """Move actors past their lane end onto the next path lane, or despawn at dead ends."""
        lt = self.lt
        gone = []
        for i in rows:
            while self.s[i] > lt.length[self.lane[i]]:
                nxt = self.path[i, 1]
                if nxt == self.pad:
                    gone.append(i)
                    break
                self.s[i] -= lt.length[self.lane[i]]
                if self.is_conn[self.lane[i]]:
                    self.granted[i] = False
                self.stopped[i] = False
                self.wait_since[i] = np.inf
                self.lc_from[i] = -1
                self.path[i, :-1] = self.path[i, 1:]
                self.path[i, -1] = self.pad
                self.lane[i] = nxt
                self._extend(self.path[i], int(self.kind[i]))
        if gone:
            keep = np.ones(len(self), bool)
            keep[gone] = False
            self._keep(keep)

    def _lane_changes(self, gap: np.ndarray, v_lead: np.ndarray, s_lane: np.ndarray,
                      s_rear: np.ndarray, s_s: np.ndarray, s_v: np.ndarray) -> None:
        """Discretionary lane changes past a slow leader and forced ones off ending merge lanes,
        when the target lane has a safe gap ahead and behind (behind: also room for the
        occupant there to slow to the changer's speed at the comfortable deceleration). s_lane
        / s_rear / s_s / s_v: the sorted occupancy (lane, rear arc length, centre arc length,
        speed)."""
        lt, cfg = self.lt, self.cfg
        lane = self.lane
        ok = (self.kind == ActorKind.VEHICLE) & (self.d == 0.0) & ~self.is_conn[lane]
        ok &= ~self.granted & (self.s < lt.length[lane] - 25.0)
        forced = self.must_merge[lane]
        slow = (gap < 40.0) & (v_lead < self.v_des - 2.0) & (gap > 2.0 * self.v + 4.0)
        rows = np.flatnonzero(ok & (forced | slow))
        if len(rows) == 0:
            return
        lane, forced = lane[rows], forced[rows]
        s, half, v = self.s[rows], self.half[rows], self.v[rows]
        key = s_lane * FAR + s_s
        for side in (lt.left, lt.right):
            target = side[lane]
            tc = np.maximum(target, 0)
            pos = np.searchsorted(key, tc * FAR + s)
            posc = np.minimum(pos, len(key) - 1)
            has_lead = (pos < len(key)) & (s_lane[posc] == tc)
            front_gap = np.where(has_lead, s_rear[posc] - (s + half), FAR)
            lead_ok = front_gap > np.maximum(cfg.min_gap_m + 0.6 * v, 4.0)
            lead_ok &= forced | (front_gap > gap[rows] + 10.0)
            pb = np.maximum(pos - 1, 0)
            has_back = (pos > 0) & (s_lane[pb] == tc)
            back_gap = np.where(has_back, (s - half) - (s_s[pb] + 2.5), FAR)
            closing = np.where(has_back, np.maximum(s_v[pb] - v, 0.0), 0.0)
            back_ok = back_gap > np.maximum(cfg.min_gap_m + 1.0 * v, 5.0) + closing ** 2 / (
                2.0 * cfg.comfort_decel_mps2)
            go = (target >= 0) & lead_ok & back_ok & (self.d[rows] == 0.0)
            for r in np.flatnonzero(go):
                i = rows[r]
                new = int(target[r])
                offset = lt.width[new] / 2 + lt.width[self.lane[i]] / 2
                self.d[i] = offset if side is lt.left else -offset
                self.lc_from[i] = self.lane[i]
                self.lane[i] = new
                self.path[i] = self.pad
                self.path[i, 0] = new
                self._extend(self.path[i], int(self.kind[i]))
                self.n_sliding += 1
        self._refresh_lanes()

    def _lat_speed(self) -> np.ndarray:
        """(T,) m/s lateral speed of a lane change at the current speeds."""
        return np.minimum(self.cfg.lat_speed_mps, self.cfg.lat_per_forward * self.v)

    def _update_pose(self) -> None:
        """Positions and headings from (lane, s, d); cyclists on car lanes keep to the kerb.
        Positions are kept as complex x + iy (`z`), `xy` is a (T, 2) float view of it."""
        lt = self.lt
        z, uc = lt.pose_complex(self.lane, self.s)
        d = self.d if self.n_sliding else None
        if self._n_bikes:
            edge = self.is_bike * self.bike_edge[self.lane]
            d = edge if d is None else d + edge
        if d is not None:
            z = z + d * 1j * np.conj(uc)  # the right-hand normal of heading h is i * exp(ih)
        if self.n_sliding:
            slide = -np.sign(self.d) * self._lat_speed()
            uc = uc * np.exp(-1j * np.arctan2(slide, np.maximum(self.v, 1.0)))
        self.z = z
        self.unit_conj = uc
        self.xy = z.view(np.float64).reshape(-1, 2)
        self.heading = -np.angle(uc)
