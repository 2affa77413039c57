"""Light and stop-sign hazards: a safety box of dynamic length in front of the ego, tested for
overlap with the trigger volumes of the lights and stop signs on the lanes the route drives.

Yellow: a yellow light is treated as red while the ego can still stop before its stop line at
the paper's maximum braking (|a_brake_max| = 5 m/s^2), and ignored once it cannot: from inside
that distance the ego clears the line before the yellow ends (3 s cover the stopping distance
up to well over 100 km/h), while braking would leave it standing in the junction. Treating a
yellow the ego could stop for as "go" instead risks arriving after it turned red, which the
leaderboard penalises.
Stop signs: a sign stays a hazard until the ego has come to a full stop (below `full_stop_mps`)
while its safety box overlaps the sign's trigger volume; after that it is cleared until the
route leaves the sign's lane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from expert.config import ExpertConfig
from sim.geometry import boxes_overlap
from sim.map import Map, TriggerBox
from sim.types import LightState


@dataclass(frozen=True)
class SafetyBox:
    """The box in front of the ego: center (2,), half extents (along, across) m, yaw rad, and
    the ego's front bumper point `front` (2,) where the box starts."""

    center: np.ndarray
    half: tuple[float, float]
    yaw: float
    front: np.ndarray

    @staticmethod
    def ahead_of(xy: np.ndarray, heading: float, ego_half_length: float, ego_width: float,
                 length_m: float) -> SafetyBox:
        fwd = np.array([math.cos(heading), math.sin(heading)])
        front = xy + fwd * ego_half_length
        return SafetyBox(front + fwd * (length_m / 2), (length_m / 2, ego_width / 2), heading,
                         front)

    def overlaps(self, t: TriggerBox) -> bool:
        return bool(boxes_overlap(self.center, np.float64(self.yaw), 2 * self.half[0],
                                  2 * self.half[1], t.center, np.float64(t.yaw),
                                  2 * t.half_extent[0], 2 * t.half_extent[1]))


class SignalHazards:
    """Remembers which stop signs the ego has already stopped at."""

    def __init__(self, world_map: Map, cfg: ExpertConfig):
        self.map = world_map
        self.cfg = cfg
        self.cleared: set[int] = set()

    def check(self, box: SafetyBox, route_lanes: np.ndarray, light_state: np.ndarray,
              speed_mps: float) -> tuple[bool, LightState, bool]:
        """(light hazard, state of the relevant light, stop-sign hazard).

        route_lanes: the lanes the route drives from the ego on (ordered, unique). The relevant
        light is the first one controlling one of them."""
        lt = self.map.lanes
        light_hazard, relevant, sign_hazard = False, LightState.NONE, False
        for lane in route_lanes.tolist():
            lid = int(lt.light[lane])
            if lid >= 0:
                light = self.map.lights[lid]
                state = LightState(int(light_state[lid]))
                if relevant == LightState.NONE:
                    relevant = state
                if state == LightState.RED or (state == LightState.YELLOW and self._can_stop(
                        light.stop_line.mean(axis=0), box.front, speed_mps)):
                    light_hazard |= box.overlaps(light.trigger)
            sid = int(lt.stop_sign[lane])
            if sid >= 0 and sid not in self.cleared and box.overlaps(
                    self.map.stop_signs[sid].trigger):
                if speed_mps < self.cfg.full_stop_mps:
                    self.cleared.add(sid)
                else:
                    sign_hazard = True
        ahead_signs = {int(x) for x in lt.stop_sign[route_lanes] if x >= 0}
        self.cleared &= ahead_signs
        return light_hazard, relevant, sign_hazard

    def _can_stop(self, line_xy: np.ndarray, front: np.ndarray, speed_mps: float) -> bool:
        """Whether the ego can stop before the line braking at |a_brake_max|."""
        dist = float(np.linalg.norm(line_xy - front))
        return speed_mps * speed_mps / (2 * abs(self.cfg.brake_max_mps2)) < dist
