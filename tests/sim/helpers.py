"""Scene-building helpers for the traffic and signal tests: quiet worlds and hand-placed cars."""

from __future__ import annotations

import numpy as np

from sim.config import WorldConfig
from sim.map import Map
from sim.traffic import Traffic
from sim.types import ActorKind, JunctionControl, LaneKind, RoadOption
from sim.world import World

FAR_RADIUS_M = 1e5


def quiet_world(map_name: str = "urban", seed: int = 0, vehicles: int = 0, pedestrians: int = 0,
                map_params: dict | None = None, radius_m: float = FAR_RADIUS_M) -> World:
    """A world reset with the ego parked off the map's lower-left corner (never in the way)."""
    cfg = WorldConfig(map=map_name, map_params=map_params or {}, vehicles_count=vehicles,
                      pedestrians_count=pedestrians, traffic_radius_m=radius_m,
                      spawn_min_dist_m=0.0)
    w = World(cfg)
    w.reset(seed, w.map.bounds[0] - np.array([80.0, 80.0]), 0.0)
    return w


def place(tr: Traffic, path: list[int], s: float, v: float, v_des: float | None = None,
          kind: ActorKind = ActorKind.VEHICLE, length: float = 4.6, width: float = 1.9) -> int:
    """Add one actor on `path[0]` at arc length `s` (m), speed `v` (m/s): `Traffic.place`."""
    return tr.place(path, s, v, v_des=v_des, kind=kind, length=length, width=width)


def clear(w: World) -> None:
    """Despawn every background vehicle."""
    w.traffic.remove(w.traffic.id.copy())


def row(tr: Traffic, aid: int) -> int:
    """Row of actor `aid` in the traffic arrays (-1 when gone)."""
    hit = np.flatnonzero(tr.id == aid)
    return int(hit[0]) if len(hit) else -1


def connector(m: Map, entry: int, turn: RoadOption | None = None) -> int:
    """A driving connector leaving entry lane `entry` (with the given turn when asked)."""
    lt = m.lanes
    for c in lt.successors[entry]:
        if c >= 0 and lt.kind[c] == LaneKind.DRIVING and (turn is None or lt.turn[c] == turn):
            return int(c)
    return -1


def exit_of(m: Map, conn: int) -> int:
    """The lane a connector leads to."""
    return int(m.lanes.successors[conn, 0])


def through_path(m: Map, entry: int, turn: RoadOption | None = RoadOption.STRAIGHT
                 ) -> list[int]:
    """[entry, connector, exit] for a movement through the junction ahead of `entry`."""
    c = connector(m, entry, turn)
    if c < 0:
        c = connector(m, entry)
    return [entry, c, exit_of(m, c)]


def junctions_of(m: Map, control: JunctionControl) -> list[int]:
    return [j.id for j in m.junctions if j.control == control]
