"""Scenario-scripted actors: stand at a start point, wait, then move straight to an end point at
a given speed and stop there. Used to make a pedestrian or cyclist cross anywhere, or to place
a vehicle a scenario drives itself. Vectorised over actors.
"""

from __future__ import annotations

import numpy as np

from sim.actors import ActorTable, IdSource
from sim.types import ActorKind, Controller, Role

SIZES = {ActorKind.PEDESTRIAN: (0.5, 0.5, 1.8), ActorKind.BICYCLE: (1.8, 0.7, 1.7),
         ActorKind.VEHICLE: (4.6, 1.9, 1.5)}


class Scripted:
    """Straight-line movers. Arrays are (S,) or (S, 2)."""

    def __init__(self, ids: IdSource):
        self.ids = ids
        self.id = np.zeros(0, np.int64)
        self.kind = np.zeros(0, np.int64)
        self.xy = np.zeros((0, 2))
        self.end = np.zeros((0, 2))
        self.heading = np.zeros(0)
        self.cruise = np.zeros(0)
        self.speed = np.zeros(0)
        self.start_t = np.zeros(0)
        self.size = np.zeros((0, 3))

    def __len__(self) -> int:
        return len(self.id)

    def add(self, kind: ActorKind, start_xy, end_xy, speed_mps: float, start_t_s: float,
            size: tuple[float, float, float] | None = None) -> int:
        """A mover of `kind` that leaves `start_xy` at `start_t_s` (s) towards `end_xy` at
        `speed_mps`. Returns its id."""
        if speed_mps < 0:
            raise ValueError(f"scripted actor: speed_mps = {speed_mps} must be >= 0")
        if size is None and ActorKind(kind) not in SIZES:
            raise ValueError(f"scripted actor: kind {ActorKind(kind).name} has no default size; "
                             "pass size=(length, width, height) in m")
        start = np.asarray(start_xy, float)
        end = np.asarray(end_xy, float)
        d = end - start
        new = int(self.ids.take(1)[0])
        self.id = np.append(self.id, new)
        self.kind = np.append(self.kind, int(kind))
        self.xy = np.vstack([self.xy, start])
        self.end = np.vstack([self.end, end])
        self.heading = np.append(self.heading, np.arctan2(d[1], d[0]))
        self.cruise = np.append(self.cruise, speed_mps)
        self.speed = np.append(self.speed, 0.0)
        self.start_t = np.append(self.start_t, start_t_s)
        self.size = np.vstack([self.size, size or SIZES[ActorKind(kind)]])
        return new

    def remove(self, ids) -> None:
        keep = ~np.isin(self.id, ids)
        for k in ("id", "kind", "xy", "end", "heading", "cruise", "speed", "start_t", "size"):
            setattr(self, k, getattr(self, k)[keep])

    def step(self, dt: float, t: float) -> None:
        """Advance movers whose start time has come (t: time at the start of the step, s)."""
        if not len(self):
            return
        rest = self.end - self.xy
        dist = np.hypot(rest[:, 0], rest[:, 1])
        go = (t >= self.start_t) & (dist > 1e-9)
        step = np.minimum(self.cruise * dt, dist)
        frac = np.where(go, step / np.maximum(dist, 1e-9), 0.0)
        self.xy = self.xy + rest * frac[:, None]
        self.speed = np.where(go & (step < dist), self.cruise, np.where(go, step / dt, 0.0))

    def table(self) -> ActorTable:
        n = len(self)
        return ActorTable(id=self.id, kind=self.kind, controller=np.full(n, Controller.SCRIPT),
                          xy=self.xy, heading=self.heading, speed=self.speed,
                          length=self.size[:, 0], width=self.size[:, 1], height=self.size[:, 2],
                          lane=np.full(n, -1), s=np.zeros(n),
                          role=np.full(n, Role.SCENARIO, np.int64))
