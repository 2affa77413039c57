"""Pedestrians: walkers on the walk graph, crossings at kerbs, and scenario-scripted crossers.

Background walkers follow walk-graph edges at their preferred speed. At a node each picks its
next edge with the episode generator (never straight back unless nothing else is offered); an
offered crosswalk edge is taken with probability `WalkerConfig.cross_share`. Before stepping onto
a crosswalk a walker WAITs at the kerb node until the crossing is allowed:

- signalized crosswalk (a crossed lane has a light): only while every such light is RED;
- unsignalized crosswalk: while no vehicle is within max(8 m, speed * gap_time_s) of the
  crosswalk centre heading towards it, and no vehicle centre is on the (slightly grown) polygon.

Once CROSSing a walker does not stop. Scripted walkers (`script_crossing`) stand at their start
for a delay, walk straight to their end at a fixed speed, then stand there.

Motion is one vectorised update over all walkers: walker i moves along a straight leg from
`_a[i]` in unit direction `_u[i]`, `pos[i]` m along a leg `leg_len[i]` m long, shifted to the
right of travel by `_lat[i] * ramp`, where the ramp grows from 0 at either node to 1 after
`RAMP_M`. `_lat` is the walker's own lateral offset (so walkers do not overlap exactly) plus, on a
crosswalk edge, the shift from the kerb-end line to the polygon's centre line (the walk graph
joins the sidewalk centres at the junction-side edge of the zebra). The ramp keeps positions
continuous through nodes. Only the few walkers that reach a node in a step run Python code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from sim.actors import ActorTable, IdSource
from sim.map import Map
from sim.types import ActorKind, Controller, LightState, Role

RAMP_M = 1.25  # distance from a node over which the lateral offset fades in, m
LATERAL_M = 0.4  # largest own lateral offset from the path, m
MIN_APPROACH_M = 8.0  # unsignalized crossing: a vehicle this close and heading in blocks, m
# a vehicle centre this close to a crosswalk polygon counts as on it, m: along the road (a car
# waiting at the stop line, 0.5 m before the stripes, stays clear of it) and across it
POLY_MARGIN_M = (2.5, 1.0)
SPAWN_MIN_M = 20.0  # maintain(): spawn at least this far from the centre when possible, m


class WalkerMode(IntEnum):
    WALK = 0  # along a sidewalk edge
    WAIT = 1  # at a kerb, waiting to be allowed onto the crosswalk edge it has chosen
    CROSS = 2  # on a crosswalk edge (does not stop)
    SCRIPT = 3  # scenario-scripted straight-line crossing


WALK, WAIT, CROSS, SCRIPT = (int(m) for m in WalkerMode)
_RED = int(LightState.RED)


@dataclass(frozen=True)
class WalkerConfig:
    """Walker behaviour. Speeds m/s, times s, probabilities in [0, 1]."""

    speed_range_mps: tuple[float, float] = (1.0, 1.6)
    gap_time_s: float = 4.0  # unsignalized crossing: wait while a vehicle would arrive within this
    cross_share: float = 0.5  # probability of taking a crosswalk edge when one is offered
    check_interval_s: float = 0.2  # a waiting walker looks again this often (arrivals at once)


# per-walker arrays, compressed together on remove / grown together on spawn
_FIELDS = ("id", "xy", "heading", "speed", "pref_speed", "mode", "from_node", "to_node", "edge",
           "crosswalk", "target", "pos", "leg_len", "delay", "_a", "_u", "_n", "_lat", "_own_lat",
           "_trip")


class Walkers:
    """All pedestrians of a world as arrays (W walkers).

    id (W,) int64; xy (W, 2) m; heading (W,) rad; speed (W,) current m/s; pref_speed (W,) m/s
    (the scripted speed for SCRIPT walkers); mode (W,) WalkerMode; from_node / to_node (W,) walk
    graph nodes of the current edge (-1 for scripted); edge (W,) walk-graph edge (-1 scripted);
    crosswalk (W,) crosswalk id of that edge or -1; target (W, 2) m end of the current leg;
    pos (W,) m along the leg; leg_len (W,) m; delay (W,) s a scripted walker still stands.
    """

    def __init__(self, world_map: Map, rng: np.random.Generator, ids: IdSource,
                 config: WalkerConfig = WalkerConfig()) -> None:
        self.map = world_map
        self.rng = rng
        self.ids = ids
        self.config = config
        g = world_map.walk_graph
        self._nodes = np.asarray(g.nodes, float)
        self._edges = np.asarray(g.edges, np.int64)
        self._edge_cw = np.asarray(g.edge_crosswalk, np.int64)
        ea, eb = self._nodes[self._edges[:, 0]], self._nodes[self._edges[:, 1]]
        self._edge_len = np.linalg.norm(eb - ea, axis=1)
        # adjacency as Python lists for the per-arrival choice: node -> [(edge, other node)]
        self._adj: list[list[tuple[int, int]]] = [[] for _ in range(len(self._nodes))]
        for e, (u, v) in enumerate(self._edges.tolist()):
            self._adj[u].append((e, v))
            self._adj[v].append((e, u))
        self._is_cw_edge = (self._edge_cw >= 0).tolist()
        self._sidewalk_edges = np.flatnonzero(self._edge_cw < 0)
        self._init_crosswalks(world_map, ea, eb)
        # state
        self.id = np.zeros(0, np.int64)
        self.xy = np.zeros((0, 2))
        self.heading = np.zeros(0)
        self.speed = np.zeros(0)
        self.pref_speed = np.zeros(0)
        self.mode = np.zeros(0, np.int64)
        self.from_node = np.zeros(0, np.int64)
        self.to_node = np.zeros(0, np.int64)
        self.edge = np.zeros(0, np.int64)
        self.crosswalk = np.zeros(0, np.int64)
        self.target = np.zeros((0, 2))
        self.pos = np.zeros(0)
        self.leg_len = np.zeros(0)
        self.delay = np.zeros(0)
        self._a = np.zeros((0, 2))  # leg start, m
        self._u = np.zeros((0, 2))  # leg unit direction
        self._n = np.zeros((0, 2))  # right of travel, unit
        self._lat = np.zeros(0)  # lateral offset at full ramp on this leg, m
        self._own_lat = np.zeros(0)  # the walker's own lateral offset, m
        self._trip = np.zeros(0)  # pos at which the leg ends (inf once a script has arrived), m
        self._n_wait = 0
        self._n_delayed = 0
        self._new_wait = False  # someone reached a kerb this step: check at once
        self._check_clock = 0.0  # s since waiting walkers last looked
        self._resize_buffers()

    # ---- static crosswalk data ---------------------------------------------------------------
    def _init_crosswalks(self, m: Map, ea: np.ndarray, eb: np.ndarray) -> None:
        """Per crosswalk: centre (C, 2), rectangle axes and half extents (grown by
        POLY_MARGIN_M), its lights as a padded (C, K) table, and the centre-line shift of its
        walk edge."""
        cws = m.crosswalks
        nc = len(cws)
        light = m.lanes.light
        self._cw_center = np.zeros((nc, 2))
        self._cw_axes = np.zeros((nc, 2, 2))  # two unit axes of the rectangle
        self._cw_half = np.zeros((nc, 2))  # half extents along those axes, m
        self._cw_reach2 = np.zeros(nc)  # squared distance beyond which nothing is on it, m^2
        lights: list[list[int]] = []
        for c, cw in enumerate(cws):
            poly = np.asarray(cw.polygon, float)
            self._cw_center[c] = poly.mean(axis=0)
            for k, corner in enumerate((poly[1], poly[3])):
                d = corner - poly[0]
                ln = float(np.linalg.norm(d))
                self._cw_axes[c, k] = d / max(ln, 1e-9)
                self._cw_half[c, k] = ln / 2 + POLY_MARGIN_M[k]
            self._cw_reach2[c] = float(np.sum(self._cw_half[c] ** 2))
            rows = {int(r[0]) for r in np.asarray(cw.lanes).reshape(-1, 3)}
            lights.append(sorted({int(light[i]) for i in rows if light[i] >= 0}))
        k_max = max([len(x) for x in lights] + [1])
        self._cw_lights = np.zeros((nc, k_max), np.int64)  # light ids, padded with 0
        self._cw_pad = np.ones((nc, k_max), bool)  # True where padding
        for c, ids in enumerate(lights):
            self._cw_lights[c, : len(ids)] = ids
            self._cw_pad[c, : len(ids)] = False
        self._cw_signalized = ~self._cw_pad[:, 0]
        self._cw_seen = np.zeros(nc, bool)  # scratch for de-duplicating crosswalks
        self._cw_slot = np.zeros(nc, np.int64)
        # lateral shift (right of u->v travel) from the edge line to the polygon centre line
        self._edge_shift = np.zeros(len(self._edges))
        for e in np.flatnonzero(self._edge_cw >= 0):
            d = (eb[e] - ea[e]) / max(self._edge_len[e], 1e-9)
            n = np.array([-d[1], d[0]])
            self._edge_shift[e] = float(np.dot(self._cw_center[self._edge_cw[e]] - ea[e], n))

    def _resize_buffers(self) -> None:
        w = len(self.id)
        self._buf1 = np.zeros(w)
        self._buf_xy = np.zeros((w, 2))
        self._buf_b = np.zeros(w, bool)

    def __len__(self) -> int:
        return len(self.id)

    # ---- spawning and removal ----------------------------------------------------------------
    def _sample_sidewalk(self, n: int, center: np.ndarray | None, r_min: float, r_max: float
                         ) -> tuple[np.ndarray, np.ndarray]:
        """n random points on sidewalk edges with r_min <= distance to `center` <= r_max.

        Returns edge ids (k,) and distance along u->v (k,) m, k <= n (fewer only when no
        sidewalk edge comes within r_max).
        """
        edges = self._sidewalk_edges
        lens = self._edge_len[edges]
        if center is not None and np.isfinite(r_max):
            a = self._nodes[self._edges[edges, 0]]
            b = self._nodes[self._edges[edges, 1]]
            ab = b - a
            t = np.clip(np.einsum("ij,ij->i", center - a, ab) / np.maximum(lens**2, 1e-12), 0, 1)
            near = np.linalg.norm(a + ab * t[:, None] - center, axis=1)
            far = np.maximum(np.linalg.norm(a - center, axis=1), np.linalg.norm(b - center, axis=1))
            ok = (near <= r_max) & (far >= r_min)
            edges, lens = edges[ok], lens[ok]
        if len(edges) == 0 or n <= 0:
            return np.zeros(0, np.int64), np.zeros(0)
        p = lens / lens.sum()
        out_e = np.zeros(n, np.int64)
        out_s = np.zeros(n)
        todo = np.arange(n)
        for _ in range(30):
            e = edges[self.rng.choice(len(edges), size=len(todo), p=p)]
            s = self.rng.random(len(todo)) * self._edge_len[e]
            out_e[todo], out_s[todo] = e, s
            if center is None:
                return out_e, out_s
            xy = self._point_on(e, s)
            d = np.linalg.norm(xy - center, axis=1)
            todo = todo[(d > r_max) | (d < r_min)]
            if len(todo) == 0:
                return out_e, out_s
        # give up on the annulus for the rest: the closest point of a random near edge
        e = out_e[todo]
        a, b = self._nodes[self._edges[e, 0]], self._nodes[self._edges[e, 1]]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", center - a, ab) / np.maximum(
            self._edge_len[e] ** 2, 1e-12), 0, 1)
        out_s[todo] = t * self._edge_len[e]
        return out_e, out_s

    def _point_on(self, e: np.ndarray, s: np.ndarray) -> np.ndarray:
        a, b = self._nodes[self._edges[e, 0]], self._nodes[self._edges[e, 1]]
        return a + (b - a) * (s / np.maximum(self._edge_len[e], 1e-12))[:, None]

    def _append(self, n: int) -> np.ndarray:
        """Grow every per-walker array by n zeroed rows; returns the new row indices."""
        w = len(self.id)
        for k in _FIELDS:
            arr = getattr(self, k)
            setattr(self, k, np.concatenate([arr, np.zeros((n, *arr.shape[1:]), arr.dtype)]))
        self._resize_buffers()
        return np.arange(w, w + n)

    def spawn(self, n: int, near_xy: np.ndarray | None = None, radius_m: float = math.inf
              ) -> np.ndarray:
        """Spawn up to n walkers at random points of sidewalk edges (never crosswalks), within
        `radius_m` of `near_xy` (2,) m when given. Returns their ids (k,) int64."""
        center = None if near_xy is None else np.asarray(near_xy, float)
        return self._spawn(n, center, 0.0, radius_m)

    def _spawn(self, n: int, center: np.ndarray | None, r_min: float, r_max: float) -> np.ndarray:
        e, s = self._sample_sidewalk(n, center, r_min, r_max)
        k = len(e)
        if k == 0:
            return np.zeros(0, np.int64)
        lo, hi = self.config.speed_range_mps
        flip = self.rng.random(k) < 0.5
        pref = self.rng.uniform(lo, hi, k)
        own = self.rng.uniform(-LATERAL_M, LATERAL_M, k)
        rows = self._append(k)
        new_ids = self.ids.take(k)
        self.id[rows] = new_ids
        self.pref_speed[rows] = pref
        self._own_lat[rows] = own
        self.mode[rows] = WALK
        for j, r in enumerate(rows.tolist()):
            ei = int(e[j])
            u, v = (int(x) for x in self._edges[ei])
            if flip[j]:
                self._set_leg(r, ei, v, float(self._edge_len[ei] - s[j]))
            else:
                self._set_leg(r, ei, u, float(s[j]))
        self.speed[rows] = pref
        self._update_xy(rows)
        return new_ids

    def script_crossing(self, start_xy: np.ndarray, end_xy: np.ndarray, speed_mps: float,
                        delay_s: float = 0.0) -> int:
        """A scenario pedestrian crossing anywhere: it stands at `start_xy` (2,) m for `delay_s`,
        walks straight to `end_xy` (2,) m at `speed_mps`, then stands there. Returns its id."""
        a = np.asarray(start_xy, float)
        b = np.asarray(end_xy, float)
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length if length > 1e-9 else np.array([1.0, 0.0])
        (r,) = self._append(1).tolist()
        self.id[r] = self.ids.take(1)[0]
        self.mode[r] = SCRIPT
        self.pref_speed[r] = speed_mps
        self.from_node[r] = self.to_node[r] = self.edge[r] = self.crosswalk[r] = -1
        self._a[r], self._u[r], self._n[r] = a, u, (-u[1], u[0])
        self.target[r] = b
        self.leg_len[r] = length
        self._trip[r] = length if length > 0 else math.inf
        self.heading[r] = math.atan2(u[1], u[0])
        self.delay[r] = max(float(delay_s), 0.0)
        if self.delay[r] > 0:
            self._n_delayed += 1
        self.speed[r] = speed_mps if self.delay[r] <= 0 and length > 0 else 0.0
        self.xy[r] = a
        return int(self.id[r])

    def remove(self, ids: np.ndarray | list[int]) -> None:
        """Remove the walkers with these ids (unknown ids are ignored)."""
        drop = np.isin(self.id, np.asarray(ids, np.int64))
        if not drop.any():
            return
        keep = ~drop
        for k in _FIELDS:
            setattr(self, k, getattr(self, k)[keep])
        self._n_wait = int(np.count_nonzero(self.mode == WAIT))
        self._n_delayed = int(np.count_nonzero((self.mode == SCRIPT) & (self.delay > 0)))
        self._resize_buffers()

    def maintain(self, center_xy: np.ndarray, count: int, radius_m: float) -> None:
        """Keep `count` background walkers within `radius_m` of `center_xy` (2,) m: remove those
        farther, then spawn the missing ones, at least ~20 m from the centre when possible.
        Scripted walkers are never removed and not counted."""
        c = np.asarray(center_xy, float)
        bg = self.mode != SCRIPT
        d = np.linalg.norm(self.xy - c, axis=1)
        far = bg & (d > radius_m)
        if far.any():
            self.remove(self.id[far])
        missing = count - int(np.count_nonzero(self.mode != SCRIPT))
        if missing > 0:
            r_min = min(SPAWN_MIN_M, 0.5 * radius_m)
            got = self._spawn(missing, c, r_min, radius_m)
            if len(got) < missing:
                self._spawn(missing - len(got), c, 0.0, radius_m)
        elif missing < 0:
            idx = np.flatnonzero(self.mode != SCRIPT)
            order = np.argsort(-np.linalg.norm(self.xy[idx] - c, axis=1), kind="stable")
            self.remove(self.id[idx[order[:-missing]]])

    # ---- legs ----------------------------------------------------------------------------------
    def _set_leg(self, r: int, edge: int, start_node: int, pos: float) -> None:
        """Put walker row r on `edge` leaving `start_node`, `pos` m along it."""
        u, v = (int(x) for x in self._edges[edge])
        end_node = v if start_node == u else u
        a = self._nodes[start_node]
        b = self._nodes[end_node]
        length = float(self._edge_len[edge])
        d = (b - a) / max(length, 1e-9)
        sign = 1.0 if start_node == u else -1.0
        self.edge[r] = edge
        self.from_node[r] = start_node
        self.to_node[r] = end_node
        self.crosswalk[r] = self._edge_cw[edge]
        self._a[r] = a
        self._u[r] = d
        self._n[r] = (-d[1], d[0])
        self._lat[r] = self._own_lat[r] + sign * self._edge_shift[edge]
        self.target[r] = b
        self.leg_len[r] = length
        self._trip[r] = length
        self.pos[r] = pos
        self.heading[r] = math.atan2(d[1], d[0])

    def _arrive(self, r: int) -> None:
        """Walker row r has reached the end of its leg: choose the next edge (or wait)."""
        if self.mode[r] == SCRIPT:
            self.pos[r] = self.leg_len[r]
            self.speed[r] = 0.0
            self._trip[r] = math.inf
            return
        while self.pos[r] >= self.leg_len[r]:
            over = float(self.pos[r] - self.leg_len[r])
            node = int(self.to_node[r])
            came = int(self.edge[r])
            opts = [(e, o) for e, o in self._adj[node] if e != came]
            cross = [x for x in opts if self._is_cw_edge[x[0]]]
            side = [x for x in opts if not self._is_cw_edge[x[0]]]
            if cross and self.rng.random() < self.config.cross_share:
                e, _ = cross[int(self.rng.integers(len(cross)))] if len(cross) > 1 else cross[0]
                self._set_leg(r, e, node, 0.0)
                self.mode[r] = WAIT
                self.speed[r] = 0.0
                self._n_wait += 1
                self._new_wait = True
                return
            if side:
                e, _ = side[int(self.rng.integers(len(side)))] if len(side) > 1 else side[0]
            else:  # dead end (or only a crossing, declined): turn back
                e = came
            self._set_leg(r, e, node, over)
            self.mode[r] = WALK

    # ---- crossing rules ------------------------------------------------------------------------
    def _allowed(self, cws: np.ndarray, light_state: np.ndarray, veh_xy: np.ndarray,
                 veh_heading: np.ndarray, veh_speed: np.ndarray) -> np.ndarray:
        """Whether walkers may step onto crosswalks `cws` (k,) now (repeats allowed): (k,) bool.

        light_state (n_lights,) LightState; veh_xy (N, 2) m, veh_heading (N,) rad,
        veh_speed (N,) m/s.
        """
        ok = np.ones(len(cws), bool)
        sig = self._cw_signalized[cws]
        if sig.any():
            c = cws[sig]
            red = light_state[self._cw_lights[c]] == _RED  # (k, K)
            ok[sig] = (red | self._cw_pad[c]).all(axis=1)
        if not len(veh_xy):
            return ok
        # nobody steps onto stripes a vehicle body stands on (a queue can spill over them)
        cx = self._cw_center[cws]
        dx = cx[:, 0:1] - veh_xy[:, 0]  # (k, N) vehicle -> crosswalk centre
        dy = cx[:, 1:2] - veh_xy[:, 1]
        d2 = dx * dx
        d2 += dy * dy
        near = d2 <= self._cw_reach2[cws][:, None]
        if near.any():
            ax = self._cw_axes[cws]  # (k, 2, 2)
            half = self._cw_half[cws]
            a0 = np.abs(dx * ax[:, 0, 0:1] + dy * ax[:, 0, 1:2]) <= half[:, 0:1]
            a1 = np.abs(dx * ax[:, 1, 0:1] + dy * ax[:, 1, 1:2]) <= half[:, 1:2]
            ok &= ~(near & a0 & a1).any(axis=1)
        if ok.any():
            # vehicles heading for the crosswalk that would arrive within gap_time_s: at a
            # signal only moving ones (a red light holds the rest; one still clearing the
            # junction after its yellow is moving), elsewhere also any within MIN_APPROACH_M
            reach = veh_speed * self.config.gap_time_s
            reach2 = np.where(sig[:, None] & ok[:, None],
                              np.where(veh_speed > 1.0, reach * reach, 0.0),
                              np.maximum(reach, MIN_APPROACH_M) ** 2)
            proj = dx * np.cos(veh_heading)
            proj += dy * np.sin(veh_heading)
            ok &= ~((proj > 0) & (d2 < reach2)).any(axis=1)
        return ok

    # ---- stepping ------------------------------------------------------------------------------
    def _update_xy(self, rows: np.ndarray | None = None) -> None:
        """Recompute xy from the leg state (all rows, or just `rows`)."""
        if rows is not None:
            pos = self.pos[rows]
            ramp = np.clip(np.minimum(pos, self.leg_len[rows] - pos) / RAMP_M, 0.0, 1.0)
            self.xy[rows] = (self._a[rows] + self._u[rows] * pos[:, None]
                             + self._n[rows] * (self._lat[rows] * ramp)[:, None])
            return
        b1, bxy = self._buf1, self._buf_xy
        np.subtract(self.leg_len, self.pos, out=b1)
        np.minimum(b1, self.pos, out=b1)
        b1 *= 1.0 / RAMP_M
        np.clip(b1, 0.0, 1.0, out=b1)
        b1 *= self._lat
        np.multiply(self._u, self.pos[:, None], out=self.xy)
        self.xy += self._a
        np.multiply(self._n, b1[:, None], out=bxy)
        self.xy += bxy

    def step(self, dt: float, light_state: np.ndarray, veh_xy: np.ndarray,
             veh_heading: np.ndarray, veh_speed: np.ndarray) -> None:
        """Advance every walker by dt s.

        light_state (n_lights,) LightState per light; veh_xy (N, 2) m, veh_heading (N,) rad,
        veh_speed (N,) m/s: the vehicles that unsignalized crossings give way to.
        """
        if len(self.id) == 0:
            return
        if self._n_delayed:
            self._tick_delays(dt)
        np.multiply(self.speed, dt, out=self._buf1)
        self.pos += self._buf1
        done = np.greater_equal(self.pos, self._trip, out=self._buf_b)
        if done.any():
            for r in np.flatnonzero(done).tolist():
                self._arrive(r)
        if self._n_wait:
            self._check_clock += dt
            if self._new_wait or self._check_clock >= self.config.check_interval_s - 1e-9:
                self._check_clock = 0.0
                self._release(light_state, veh_xy, veh_heading, veh_speed)
        self._new_wait = False
        self._update_xy()

    def _tick_delays(self, dt: float) -> None:
        rows = np.flatnonzero((self.mode == SCRIPT) & (self.delay > 0))
        self.delay[rows] -= dt
        go = rows[self.delay[rows] <= 0]
        if len(go):
            # start moving exactly when the delay ran out: after this step's advance the walker
            # is speed * (time since the delay ended) along its leg
            sp = self.pref_speed[go]
            self.pos[go] = -sp * (dt + self.delay[go])
            self.speed[go] = np.where(self.leg_len[go] > 0, sp, 0.0)
            self.delay[go] = 0.0
            self._n_delayed -= len(go)

    def _release(self, light_state: np.ndarray, veh_xy: np.ndarray, veh_heading: np.ndarray,
                 veh_speed: np.ndarray) -> None:
        """Let WAITing walkers onto their crosswalk where it is allowed now."""
        rows = np.flatnonzero(self.mode == WAIT)
        cws = self.crosswalk[rows]
        if len(rows) > 8:  # many waiting: look at each crosswalk once
            seen = self._cw_seen
            seen[:] = False
            seen[cws] = True
            uniq = np.flatnonzero(seen)
            self._cw_slot[uniq] = np.arange(len(uniq))
            cws, back = uniq, self._cw_slot[cws]
        else:
            back = None
        ok = self._allowed(cws, np.asarray(light_state), np.asarray(veh_xy, float).reshape(-1, 2),
                           np.asarray(veh_heading, float), np.asarray(veh_speed, float))
        if back is not None:
            ok = ok[back]
        if ok.any():
            go = rows[ok]
            self.mode[go] = CROSS
            self.speed[go] = self.pref_speed[go]
            self._n_wait -= len(go)

    # ---- queries -------------------------------------------------------------------------------
    def crosswalk_busy(self) -> np.ndarray:
        """(n_crosswalks,) bool: some walker is on the crosswalk (mode CROSS)."""
        busy = np.zeros(len(self.map.crosswalks), bool)
        busy[self.crosswalk[self.mode == CROSS]] = True
        return busy

    def table(self) -> ActorTable:
        """The walkers as actor-table rows (W rows)."""
        w = len(self.id)
        scripted = self.mode == SCRIPT
        return ActorTable(
            id=self.id.copy(),
            kind=np.full(w, int(ActorKind.PEDESTRIAN), np.int64),
            controller=np.where(scripted, int(Controller.SCRIPT), int(Controller.WALKER)),
            xy=self.xy.copy(), heading=self.heading.copy(), speed=self.speed.copy(),
            length=np.full(w, 0.5), width=np.full(w, 0.5), height=np.full(w, 1.8),
            lane=np.full(w, -1, np.int64), s=np.zeros(w),
            role=np.where(scripted, Role.SCENARIO, Role.BACKGROUND))


__all__ = ["CROSS", "SCRIPT", "WAIT", "WALK", "WalkerConfig", "WalkerMode", "Walkers"]
