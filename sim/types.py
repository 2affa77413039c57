"""Enumerations shared across the world: actor kinds, lane kinds, signals, road options.

Integer values are stable: they are stored in actor tables, dataset shards and run logs.
"""

from __future__ import annotations

from enum import IntEnum


class ActorKind(IntEnum):
    """What an actor (or the thing it collided with) is."""

    VEHICLE = 0
    PEDESTRIAN = 1
    BICYCLE = 2
    STATIC = 3


class Role(IntEnum):
    """What an actor is there for (`ActorTable.role`)."""

    BACKGROUND = 0  # background traffic (cars; the ego's row too)
    SCENARIO = 1  # placed by a scenario (never despawned by the traffic's `maintain`)
    EMERGENCY = 2  # an emergency vehicle of a scenario (never despawned either)
    TRUCK = 3  # background traffic, a truck


BACKGROUND_ROLES: tuple[Role, ...] = (Role.BACKGROUND, Role.TRUCK)  # what CARLA's background
# activity keeps around the ego


class Controller(IntEnum):
    """Who moves an actor each step."""

    EGO = 0  # kinematic bicycle driven by throttle / steer / brake
    TRAFFIC = 1  # lane-following background traffic (IDM, lane changes, junction rules)
    WALKER = 2  # pedestrian on the sidewalk graph
    SCRIPT = 3  # scenario-scripted straight-line motion at a given speed


class LaneKind(IntEnum):
    DRIVING = 0
    BIKE = 1
    PARKING = 2


class JunctionControl(IntEnum):
    """How right of way is decided in a junction."""

    SIGNALIZED = 0  # traffic lights, permissive turns yield to straight traffic
    ALL_WAY_STOP = 1  # stop sign on every arm, first come first served
    PRIORITY = 2  # minor arms have stop signs and yield to the major road
    UNCONTROLLED = 3  # merge / diverge or a bend: only conflicts matter


class LightState(IntEnum):
    NONE = 0
    GREEN = 1
    YELLOW = 2
    RED = 3


class RoadOption(IntEnum):
    """CARLA's navigation commands (same integer values as carla.agents RoadOption)."""

    VOID = -1
    LEFT = 1
    RIGHT = 2
    STRAIGHT = 3
    LANEFOLLOW = 4
    CHANGELANELEFT = 5
    CHANGELANERIGHT = 6
