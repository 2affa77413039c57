"""Traffic-light controllers, evaluated for all lights at once from the simulation time."""

from __future__ import annotations

import numpy as np

from sim.map import Map
from sim.types import LightState


class Signals:
    """Light states of a map as a pure function of time, plus scenario overrides.

    Each controller cycles its phases: green for `green_s`, yellow for `yellow_s`, then red for
    `all_red_s` with every phase red, then the next phase. `state(t)` is (n_lights,) LightState.
    """

    def __init__(self, world_map: Map):
        self.map = world_map
        ctrl = world_map.controllers
        n = len(world_map.lights)
        self.ctrl_of = np.zeros(n, np.int64)
        self.phase_of = np.zeros(n, np.int64)
        for c in ctrl:
            for k, ids in enumerate(c.phases):
                self.ctrl_of[list(ids)] = c.id
                self.phase_of[list(ids)] = k
        self.green = np.array([c.green_s for c in ctrl] or [1.0])[self.ctrl_of]
        self.yellow = np.array([c.yellow_s for c in ctrl] or [1.0])[self.ctrl_of]
        self.slot = np.array([c.green_s + c.yellow_s + c.all_red_s for c in ctrl] or [1.0])[
            self.ctrl_of]
        self.cycle = np.array([c.cycle_s for c in ctrl] or [1.0])[self.ctrl_of]
        self.offset = np.array([c.offset_s for c in ctrl] or [0.0])[self.ctrl_of]
        self.forced = np.full(n, -1, np.int64)  # LightState forced by a scenario, -1: none
        self.lane_light = world_map.lanes.light
        self._cache: tuple[float, float, np.ndarray] | None = None
        self._lane_cache: tuple[np.ndarray, np.ndarray] | None = None

    def state(self, t: float) -> np.ndarray:
        """(n_lights,) LightState at time t (s). Cached until the next change of any light."""
        if self._cache is not None and self._cache[0] <= t < self._cache[1]:
            return self._cache[2]
        tc = (t + self.offset) % self.cycle
        active = np.floor(tc / self.slot).astype(np.int64)
        within = tc - active * self.slot
        own = np.where(within < self.green, LightState.GREEN,
                       np.where(within < self.green + self.yellow, LightState.YELLOW,
                                LightState.RED))
        out = np.where(active == self.phase_of, own, LightState.RED)
        out = np.where(self.forced >= 0, self.forced, out).astype(np.int64)
        # the next change: the end of the green or yellow part, or of the slot
        bounds = np.where(within < self.green, self.green,
                          np.where(within < self.green + self.yellow, self.green + self.yellow,
                                   self.slot))
        until = t + float(np.min(bounds - within, initial=np.inf))
        self._cache = (t, until, out)
        return out

    def lane_state(self, light_state: np.ndarray) -> np.ndarray:
        """(L,) LightState of each lane's light (NONE for lanes without one)."""
        if self._lane_cache is not None and self._lane_cache[0] is light_state:
            return self._lane_cache[1]
        if len(light_state) == 0:
            out = np.zeros(len(self.lane_light), np.int64)
        else:
            out = np.where(self.lane_light >= 0, light_state[np.maximum(self.lane_light, 0)],
                           LightState.NONE)
        self._lane_cache = (light_state, out)
        return out

    def force(self, light_ids: list[int] | np.ndarray, state: LightState | int) -> None:
        """Pin lights to a state (a scenario's PriorityAtJunction); state -1 releases them."""
        self.forced[np.asarray(light_ids, np.int64)] = int(state)
        self._cache = None
