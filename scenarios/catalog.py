"""The scenario catalogue: the 29 Leaderboard 2.0 scenario types this project runs (those that do
not force leaving the lane to pass an obstacle; REFERENCE.md section 4), with their parameters'
defaults as the leaderboard documents them and where on a route they belong.

The names are the leaderboard's, exactly: route files carry them in `<scenario type=...>` and the
scenario registry registers its behaviours under the same names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from scenarios.route_file import ParamValue


@dataclass(frozen=True)
class ScenarioType:
    """One scenario type: its leaderboard `name`, where it goes (`place`: "start" (first on the
    route, by a parking lane), "junction" (before a junction entry), "road" (a straight stretch),
    "highway" (highway maps)), a one-line `summary`, `defaults` (parameter name -> ParamValue) and
    `points` (names of point parameters `<name x y z/>` the type takes; no default: a behaviour
    derives them from the map when a route file leaves them out)."""

    name: str
    place: str
    summary: str
    defaults: dict[str, ParamValue] = field(default_factory=dict)
    points: tuple[str, ...] = ()


def _v(value: float | int | str) -> ParamValue:
    return ParamValue(value=value)


def _r(lo: float, hi: float) -> ParamValue:
    return ParamValue(range=(lo, hi))


_FLOW = {"flow_speed": _v(10), "source_dist_interval": _r(20, 50)}
_FLOW_POINTS = ("start_actor_flow", "end_actor_flow")
_TURN_FLOW = {"flow_speed": _v(20), "source_dist_interval": _r(25, 50)}

_TYPES = (
    ScenarioType("ParkingExit", "start",
                 "ego starts in a parking spot between two parked cars and merges into traffic",
                 {"direction": _v("right"), "front_vehicle_distance": _v(20),
                  "behind_vehicle_distance": _v(10), "flow_distance": _v(25)}),
    ScenarioType("ParkingCutIn", "road", "a parked car cuts in front at about 13 m/s",
                 {"direction": _v("right")}),
    ScenarioType("StaticCutIn", "road", "a car from a stopped side-lane queue cuts in",
                 {"distance": _v(100), "direction": _v("right")}),
    ScenarioType("HighwayCutIn", "highway", "an on-ramp car merges in front at 80% speed",
                 {}, ("other_actor_location",)),
    ScenarioType("HardBreakRoute", "road", "vehicles ahead brake to a stop for about 10 s"),
    ScenarioType("ControlLoss", "road",
                 "debris; noise on the ego's controls near it (throttle +-0.03, steer +-0.055)"),
    ScenarioType("DynamicObjectCrossing", "road",
                 "a pedestrian or cyclist steps out from behind a prop at about 2 m/s",
                 {"distance": _v(12), "direction": _v("right"),
                  "blocker_model": _v("static.prop.vendingmachine"), "crossing_angle": _v(0)}),
    ScenarioType("ParkingCrossingPedestrian", "road",
                 "a pedestrian steps out from behind a parked car at about 2 m/s",
                 {"distance": _v(12), "direction": _v("right"), "crossing_angle": _v(0)}),
    ScenarioType("PedestrianCrossing", "junction",
                 "3 pedestrians cross at a junction at 1.3-2 m/s"),
    ScenarioType("VehicleTurningRoute", "junction", "a cyclist crosses just after the ego turns"),
    ScenarioType("VehicleTurningRoutePedestrian", "junction",
                 "a pedestrian crosses just after the ego turns"),
    ScenarioType("OppositeVehicleRunningRedLight", "junction",
                 "an emergency vehicle runs the red light across the junction at 60 km/h",
                 {"direction": _v("right")}),
    ScenarioType("OppositeVehicleTakingPriority", "junction",
                 "an emergency vehicle crosses an unsignalized junction at 60 km/h",
                 {"direction": _v("right")}),
    ScenarioType("BlockedIntersection", "junction",
                 "a stopped car 5 m past the turn blocks the exit"),
    ScenarioType("PriorityAtJunction", "junction", "support scenario: the ego's light is green"),
    ScenarioType("SignalizedJunctionLeftTurn", "junction",
                 "unprotected left turn across oncoming flow at a signalized junction",
                 dict(_TURN_FLOW)),
    ScenarioType("NonSignalizedJunctionLeftTurn", "junction",
                 "unprotected left turn across oncoming flow at an unsignalized junction",
                 dict(_TURN_FLOW)),
    ScenarioType("SignalizedJunctionRightTurn", "junction",
                 "right turn merging into flow from the left at a signalized junction",
                 dict(_TURN_FLOW)),
    ScenarioType("NonSignalizedJunctionRightTurn", "junction",
                 "right turn merging into flow from the left at an unsignalized junction",
                 dict(_TURN_FLOW)),
    ScenarioType("CrossingBicycleFlow", "junction", "a bike-lane flow crosses the ego's turn",
                 {"flow_speed": _v(10), "source_dist_interval": _r(20, 50)},
                 ("start_actor_flow",)),
    ScenarioType("EnterActorFlow", "highway", "highway on-ramp merge into a flow",
                 dict(_FLOW), _FLOW_POINTS),
    ScenarioType("EnterActorFlowV2", "highway", "highway on-ramp merge into a flow (variant)",
                 dict(_FLOW), _FLOW_POINTS),
    ScenarioType("MergerIntoSlowTraffic", "highway", "merge into slow traffic",
                 dict(_FLOW), _FLOW_POINTS),
    ScenarioType("MergerIntoSlowTrafficV2", "highway", "merge into slow traffic (variant)",
                 dict(_FLOW), _FLOW_POINTS),
    ScenarioType("HighwayExit", "highway", "cross the flow to take an exit",
                 dict(_FLOW), _FLOW_POINTS),
    ScenarioType("InterurbanActorFlow", "junction", "left turn off the road across a flow",
                 dict(_FLOW), _FLOW_POINTS),
    ScenarioType("InterurbanAdvancedActorFlow", "junction",
                 "left turn onto the road, crossing one flow and merging into another",
                 dict(_FLOW), ("start_actor_flow", "end_actor_flow", "start_actor_flow_2",
                               "end_actor_flow_2")),
    ScenarioType("InvadingTurn", "junction",
                 "oncoming flow cuts into the ego's lane on a turn; the ego shifts within its lane",
                 {"distance": _v(100), "offset": _v(0.25)}),
    ScenarioType("YieldToEmergencyVehicle", "highway",
                 "an emergency vehicle approaches from behind; the ego changes lanes to let it by",
                 {"distance": _v(140)}),
)

SCENARIO_TYPES: dict[str, ScenarioType] = {t.name: t for t in _TYPES}
"""The 29 scenario types by leaderboard name (REFERENCE.md section 4), in the reference's order."""

# Leaderboard 2.0 types that force leaving the lane to pass an obstacle (the paper left them out).
EXCLUDED_TYPES: tuple[str, ...] = (
    "Accident", "AccidentTwoWays", "ConstructionObstacle", "ConstructionObstacleTwoWays",
    "ParkedObstacle", "ParkedObstacleTwoWays", "HazardAtSideLane", "HazardAtSideLaneTwoWays",
    "VehicleOpensDoorTwoWays")

assert len(SCENARIO_TYPES) == 29, len(SCENARIO_TYPES)

__all__ = ["EXCLUDED_TYPES", "SCENARIO_TYPES", "ScenarioType"]
