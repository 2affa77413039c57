"""Built-in route sets, generated from seeds over our four map kinds.

`generate_routes(n, seed, split)` draws `n` routes: maps cycle through urban, residential, rural
and highway (from a seeded offset) with a map seed drawn from the split's pool (`SPLIT_SEEDS`:
train / val / test from 0..99, eval from 1000.., so eval shares no map seed, hence no route, with
the others). Each route is a chain of planned legs between random lane points, ~400..1000 m,
written as sparse keypoints every ~50 m (outside junctions and lane changes) plus its end. Weather
keyframes at 0 and 100 % are CARLA presets (day / sunset / night, dry / wet / rain). Scenarios sit
on trigger points of the dense route (`dense_route`) picked by location:
- ParkingExit first when the route starts on a lane with parking at its kerb;
- junction types ~10 m before each junction entry, by control and turn (signalized left turn,
  red-light runner, blocked exit, pedestrian crossing, turning-route cyclist, ...);
- highway types at on-ramp merges (EnterActorFlow, MergerIntoSlowTraffic), before exits
  (HighwayExit), beside merge lanes (HighwayCutIn) and on multi-lane stretches
  (YieldToEmergencyVehicle);
- road types on straight stretches (HardBreakRoute, DynamicObjectCrossing, ControlLoss,
  StaticCutIn; ParkingCutIn / ParkingCrossingPedestrian beside parking lanes).
Scenarios are at least `SCENARIO_GAP_M` apart along the route; parameters are the catalogue's
defaults (a few varied by the seed). Same (n, seed, split) -> identical routes, identical XML.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import replace
from functools import lru_cache

import numpy as np

from scenarios.catalog import SCENARIO_TYPES
from scenarios.placement import empty_world, placement_error
from scenarios.route_file import (
    ParamValue,
    RouteSpec,
    ScenarioSpec,
    dense_route,
    scenarios_on_route,
    town_name,
)
from sim.map import Map
from sim.maps import build_map
from sim.route import Route, planner_for
from sim.sensors.weather import PRESETS, Weather
from sim.types import JunctionControl, LaneKind, RoadOption
from sim.world import World

MAP_MIX: tuple[str, ...] = ("urban", "residential", "rural", "highway")
SPLITS: tuple[str, ...] = ("train", "val", "test", "eval")
SPLIT_SEEDS: dict[str, range] = {
    "train": range(0, 70), "val": range(70, 85), "test": range(85, 100),
    "eval": range(1000, 1100)}
"""Map seed pools per split, pairwise disjoint."""
BUILTIN_SETS: dict[str, tuple[int, int]] = {
    "train": (12, 0), "val": (3, 1), "test": (3, 2), "eval": (6, 3)}
"""Built-in sets: split -> (number of routes, generator seed)."""

MIN_ROUTE_M, MAX_ROUTE_M = 400.0, 1000.0
KEYPOINT_SPACING_M = 50.0
SCENARIO_GAP_M = 60.0  # least spacing of two trigger points along the route
JUNCTION_LEAD_M = 10.0  # junction scenarios trigger this far before the entry
ROAD_SLOT_M = 90.0  # spacing of candidate road-scenario slots on straight stretches

# Weather families: (noon, sunset, night) preset names (CARLA's spellings), with draw weights.
WEATHER_FAMILIES: dict[str, tuple[tuple[str, str, str], float]] = {
    "clear": (("ClearNoon", "ClearSunset", "ClearNight"), 0.3),
    "cloudy": (("CloudyNoon", "CloudySunset", "CloudyNight"), 0.2),
    "wet": (("WetNoon", "WetSunset", "WetNight"), 0.1),
    "wet_cloudy": (("WetCloudyNoon", "WetCloudySunset", "WetCloudyNight"), 0.1),
    "soft_rain": (("SoftRainNoon", "SoftRainSunset", "SoftRainNight"), 0.15),
    "mid_rain": (("MidRainyNoon", "MidRainSunset", "MidRainyNight"), 0.1),
    "hard_rain": (("HardRainNoon", "HardRainSunset", "HardRainNight"), 0.05),
}


def _check_split(split: str) -> None:
    if split not in SPLIT_SEEDS:
        raise ValueError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")


@lru_cache(maxsize=16)
def _map(name: str, seed: int) -> Map:
    return build_map(name, seed)


# ---- the route itself -------------------------------------------------------------------------
def _chain(m: Map, rng: np.random.Generator, target_m: float) -> Route | None:
    """A route of about `target_m` m: planned legs between random lane points outside
    junctions, joined, cut at the first point past `target_m` outside junctions. None when the
    draws do not reach MIN_ROUTE_M."""
    planner = planner_for(m)
    lt = m.lanes
    cand = np.flatnonzero(planner.drivable & (lt.junction == -1) & (lt.length > 20.0))
    if len(cand) == 0:
        return None
    w = lt.length[cand] / lt.length[cand].sum()
    a = int(rng.choice(cand, p=w))
    if m.name == "highway" and rng.random() < 0.5:  # half the highway routes enter by a ramp
        slow = lt.speed_limit[cand] < 0.8 * float(lt.speed_limit[cand].max())
        onramps = [int(c) for c in cand[slow] if (lt.successors[c] >= 0).any()]
        if onramps:
            a = onramps[int(rng.integers(len(onramps)))]
    cur = (a, float(rng.uniform(0.1, 0.6)) * float(lt.length[a]))
    legs: list[Route] = []
    total = 0.0
    for _ in range(80):
        if total >= target_m:
            break
        g = int(rng.choice(cand, p=w))
        goal = (g, float(rng.uniform(0.2, 0.8)) * float(lt.length[g]))
        if g == cur[0]:
            continue
        try:
            leg = planner.plan_lanes(cur, goal)
        except ValueError:
            continue
        if leg.length_m < 40.0:
            continue
        legs.append(leg)
        total += leg.length_m
        cur = goal
    if total < MIN_ROUTE_M:
        return None
    names = ("points", "options", "lanes", "s", "heading")
    parts = [legs[0]] + [Route(*(getattr(r, f)[1:] for f in names)) for r in legs[1:]]
    full = Route(*(np.concatenate([getattr(r, f) for r in parts]) for f in names))
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(full.points, axis=0), axis=1))])
    free = (lt.junction[full.lanes] == -1) & (full.options == int(RoadOption.LANEFOLLOW))
    past = np.flatnonzero((cum >= target_m) & free)
    end = int(past[0]) if len(past) else len(full) - 1
    return Route(*(getattr(full, f)[:end + 1] for f in names))


def _keypoints(m: Map, route: Route) -> np.ndarray:
    """Sparse keypoints (K, 3) of a dense route: its start, a point every ~KEYPOINT_SPACING_M m
    moved forward out of junctions and lane changes, and its end; rounded to 1 cm."""
    free = (m.lanes.junction[route.lanes] == -1) & (route.options == int(RoadOption.LANEFOLLOW))
    step = int(KEYPOINT_SPACING_M)
    idx = [0]
    for i in range(step, len(route) - step // 2, step):
        ahead = np.flatnonzero(free[i: i + step // 2])
        if len(ahead) and i + ahead[0] - idx[-1] >= 10:
            idx.append(int(i + ahead[0]))
    if len(route) - 1 - idx[-1] < 10 and len(idx) > 1:
        idx.pop()
    idx.append(len(route) - 1)
    pts = np.round(route.points[idx], 2)
    return np.column_stack([pts, np.zeros(len(pts))])


def _weathers(rng: np.random.Generator) -> list[tuple[float, Weather]]:
    """Keyframes at 0 and 100 %: one weather family, a start time of day and the same or the
    next one at the end (noon -> sunset -> night)."""
    fams = list(WEATHER_FAMILIES)
    p = np.array([WEATHER_FAMILIES[f][1] for f in fams])
    names = WEATHER_FAMILIES[fams[int(rng.choice(len(fams), p=p / p.sum()))]][0]
    t0 = int(rng.integers(3))
    t1 = min(t0 + int(rng.integers(2)), 2)
    return [(0.0, PRESETS[names[t0]]), (100.0, PRESETS[names[t1]])]


# ---- where scenarios go -----------------------------------------------------------------------
def _parking_right(m: Map) -> set[int]:
    """Driving lanes with a parking lane at their kerb side."""
    lt = m.lanes
    out: set[int] = set()
    for road in m.roads:
        for group in road.groups:
            if any(lt.kind[g] == LaneKind.PARKING for g in group):
                drive = [g for g in group if lt.kind[g] == LaneKind.DRIVING]
                if drive:
                    out.add(int(drive[-1]))
    return out


def _junction_types(m: Map, junction_id: int, turn: int) -> list[str]:
    """Scenario types that fit entering junction `junction_id` with connector turn `turn`."""
    j = next((x for x in m.junctions if x.id == junction_id), None)
    if j is None:
        return []
    turning = turn in (RoadOption.LEFT, RoadOption.RIGHT)
    has_cross = any(c.junction_id == junction_id for c in m.crosswalks)
    common = ["BlockedIntersection"] if turning else []
    if turning:
        common += ["VehicleTurningRoute", "VehicleTurningRoutePedestrian"]
        if bool((m.lanes.kind == LaneKind.BIKE).any()):
            common.append("CrossingBicycleFlow")
    if has_cross:
        common.append("PedestrianCrossing")
    if j.control == JunctionControl.SIGNALIZED:
        own = {RoadOption.LEFT: ["SignalizedJunctionLeftTurn"],
               RoadOption.RIGHT: ["SignalizedJunctionRightTurn"]}.get(
            RoadOption(turn), ["OppositeVehicleRunningRedLight", "PriorityAtJunction"])
    elif j.control in (JunctionControl.PRIORITY, JunctionControl.ALL_WAY_STOP):
        own = {RoadOption.LEFT: ["NonSignalizedJunctionLeftTurn"],
               RoadOption.RIGHT: ["NonSignalizedJunctionRightTurn"]}.get(
            RoadOption(turn), ["OppositeVehicleTakingPriority"])
        if m.name == "rural" and turn == RoadOption.LEFT:
            own += ["InterurbanActorFlow", "InterurbanAdvancedActorFlow"]
    else:  # uncontrolled: bends and merges
        return ["InvadingTurn"] if turning else []
    # The junction's own type twice: it is the point of stopping here.
    return own + own + common


def _slots(m: Map, dense: Route) -> list[tuple[int, list[str], str]]:
    """Candidate (trigger index, suitable types, reason) slots along the dense route."""
    lt = m.lanes
    lanes = dense.lanes
    junc = lt.junction[lanes]
    n = len(dense)
    out: list[tuple[int, list[str], str]] = []
    lead = int(JUNCTION_LEAD_M)
    # junction entries
    for i in np.flatnonzero((junc[1:] >= 0) & (junc[:-1] == -1)) + 1:
        t = int(i) - lead
        if t < 0 or (junc[max(t - 1, 0): i] >= 0).any():
            continue
        k = int(i) + int(np.argmax(junc[i:] != junc[i])) if (junc[i:] != junc[i]).any() else n
        opts = dense.options[i:k]
        turns = [o for o in opts if o in (RoadOption.LEFT, RoadOption.RIGHT, RoadOption.STRAIGHT)]
        turn = int(turns[0]) if turns else int(RoadOption.LANEFOLLOW)
        types = _junction_types(m, int(junc[i]), turn)
        if types:
            out.append((t, types, "junction"))
    # highway: ramps are the lanes below 80 % of the route's top speed limit
    speed = lt.speed_limit[lanes]
    ramp = speed < 0.8 * float(speed.max())
    if m.name == "highway":
        for i in np.flatnonzero(ramp[:-1] & ~ramp[1:]) + 1:  # on-ramp joins the mainline
            t = max(int(i) - 20, 0)
            out.append((t, ["EnterActorFlow", "EnterActorFlowV2", "MergerIntoSlowTraffic",
                            "MergerIntoSlowTrafficV2"], "merge"))
        for i in np.flatnonzero(~ramp[:-1] & ramp[1:]) + 1:  # route leaves by an off-ramp
            t = max(int(i) - 80, 0)
            out.append((t, ["HighwayExit"], "exit"))
    # straight stretches
    head = np.unwrap(dense.heading)
    parking = _parking_right(m)
    margin = 15
    for t in range(margin, n - margin, int(ROAD_SLOT_M)):
        win = slice(t - margin, t + margin)
        if (junc[win] >= 0).any() or (dense.options[win] != int(RoadOption.LANEFOLLOW)).any():
            continue
        if abs(head[t + margin] - head[t - margin]) > math.radians(8.0) or ramp[t]:
            continue
        lane = int(lanes[t])
        if m.name == "highway":
            types = ["HardBreakRoute", "ControlLoss"]
            if lt.left[lane] >= 0 or lt.right[lane] >= 0:
                types.append("YieldToEmergencyVehicle")
            right = int(lt.right[lane])
            if right >= 0 and any(p >= 0 and speed.max() * 0.8 > lt.speed_limit[p]
                                  for p in lt.predecessors[right]):
                types += ["HighwayCutIn", "HighwayCutIn"]
        else:
            types = ["HardBreakRoute", "DynamicObjectCrossing", "ControlLoss"]
            if lt.right[lane] >= 0 or lane in parking:
                types.append("StaticCutIn")
            if lane in parking:
                types += ["ParkingCutIn", "ParkingCrossingPedestrian"]
        out.append((t, types, "road"))
    return sorted(out, key=lambda x: x[0])


def _point_params(m: Map, typ: str, dense: Route, t: int) -> dict[str, ParamValue]:
    """Point parameters that follow simply from the highway's lanes: the mainline flow lane of
    an on-ramp merge (start_actor_flow / end_actor_flow) and the on-ramp of a cut-in
    (other_actor_location). Other types leave their points to the behaviours."""
    lt = m.lanes

    def point(lane: int, s: float) -> ParamValue:
        xy, _h = lt.pose(np.array([lane]), np.array([s]))
        return ParamValue(point=(round(float(xy[0, 0]), 2), round(float(xy[0, 1]), 2), 0.0))

    if typ in ("EnterActorFlow", "EnterActorFlowV2", "MergerIntoSlowTraffic",
               "MergerIntoSlowTrafficV2"):
        ramp = lt.speed_limit[dense.lanes] < 0.8 * float(lt.speed_limit[dense.lanes].max())
        after = np.flatnonzero(~ramp[t:])
        if len(after):
            merge_lane = int(dense.lanes[t + after[0]])
            flow = int(lt.left[merge_lane])
            if flow >= 0:
                return {"start_actor_flow": point(flow, 0.0),
                        "end_actor_flow": point(flow, float(lt.length[flow]))}
    if typ == "HighwayCutIn":
        right = int(lt.right[int(dense.lanes[t])])
        ramps = [int(p) for p in lt.predecessors[right] if p >= 0] if right >= 0 else []
        if ramps:
            return {"other_actor_location": point(ramps[0], 0.0)}
    return {}


def _params(m: Map, typ: str, dense: Route, t: int, rng: np.random.Generator
            ) -> dict[str, ParamValue]:
    params = dict(SCENARIO_TYPES[typ].defaults)
    if "direction" in params and typ.startswith("OppositeVehicle"):
        params["direction"] = ParamValue(value=str(rng.choice(["left", "right"])))
    if "flow_speed" in params and typ.endswith(("LeftTurn", "RightTurn")):
        params["flow_speed"] = ParamValue(value=float(rng.choice([8.3, 10.0, 13.0, 16.6, 20.0])))
    params.update(_point_params(m, typ, dense, t))
    return params


def _scenarios(m: Map, dense: Route, rng: np.random.Generator, world: World,
               only: frozenset[str] | None = None,
               weights: Mapping[str, float] | None = None) -> list[ScenarioSpec]:
    """Scenarios on `dense`: ParkingExit first where it fits, then slots at least
    SCENARIO_GAP_M apart, each with a type drawn among those suiting it (favouring types not
    yet used on this route); with `only`, of those types alone (slots that suit none stay
    free); with `weights` (`type_weights`), drawn in proportion to them, and never a type
    of weight 0 (ParkingExit, which has the route's start to itself, is placed where it fits
    unless its weight is 0). Each is placed only where its own set-up succeeds on `world`
    (an empty world of the map: scenarios.placement); one that does not gives way to another
    type of its slot (drawn from a stream of the slot's own, so the other scenarios stay as
    they are), or leaves the slot free."""
    chosen: list[tuple[int, str, list[str]]] = []

    def weight(typ: str) -> float:
        return 1.0 if weights is None else float(weights.get(typ, 1.0))

    if (only is None or "ParkingExit" in only) and weight("ParkingExit") > 0 \
            and int(dense.lanes[0]) in _parking_right(m):
        chosen.append((0, "ParkingExit", ["ParkingExit"]))
    last = chosen[-1][0] if chosen else -10**9
    used: dict[str, int] = {}
    for t, types, kind in _slots(m, dense):
        if only is not None:
            types = [x for x in types if x in only]
        if weights is not None:
            types = [x for x in types if weight(x) > 0]
        if not types or t - last < SCENARIO_GAP_M or (kind == "road" and rng.random() < 0.35):
            continue
        fresh = [x for x in types if x not in used] or types
        if weights is None:
            typ = str(fresh[int(rng.integers(len(fresh)))])
        else:
            w = np.array([weight(x) for x in fresh])
            typ = str(fresh[int(rng.choice(len(fresh), p=w / w.sum()))])
        used[typ] = used.get(typ, 0) + 1
        chosen.append((t, typ, types))
        last = t
    out: list[ScenarioSpec] = []
    count: dict[str, int] = {}

    def spec(t: int, typ: str, draw: np.random.Generator) -> ScenarioSpec:
        x, y = (round(float(v), 2) for v in dense.points[t])
        yaw = round(math.degrees(float(dense.heading[t])), 1)
        return ScenarioSpec(f"{typ}_{count.get(typ, 0) + 1}", typ, (x, y, 0.0, yaw),
                            _params(m, typ, dense, t, draw))

    for t, typ, types in chosen:
        s = spec(t, typ, rng)
        if placement_error(world, dense, s) is not None:
            alt = np.random.default_rng([t, zlib.crc32(typ.encode())])
            others = [x for x in dict.fromkeys(types) if x != typ]
            s = None
            for other in (others[k] for k in alt.permutation(len(others))):
                s = spec(t, other, alt)
                if placement_error(world, dense, s) is None:
                    break
                s = None
        if s is not None:
            count[s.type] = count.get(s.type, 0) + 1
            out.append(s)
    return out


# ---- public -----------------------------------------------------------------------------------
def generate_route(route_id: str, map_name: str, map_seed: int, rng: np.random.Generator,
                   max_tries: int = 20, only: frozenset[str] | None = None,
                   weights: Mapping[str, float] | None = None) -> RouteSpec:
    """One route on map (`map_name`, `map_seed`), drawn from `rng`; its scenarios lie on its
    dense route (checked). With `only` (scenario type names), scenarios of those types alone,
    and a route that holds none of them is drawn again; `weights`: the types' draw weights
    (`type_weights`)."""
    m = _map(map_name, int(map_seed))
    world = empty_world(map_name, int(map_seed))
    for _ in range(max_tries):
        route = _chain(m, rng, float(rng.uniform(MIN_ROUTE_M, MAX_ROUTE_M)))
        if route is None:
            continue
        bare = RouteSpec(route_id, town_name(map_name, map_seed), _weathers(rng),
                         _keypoints(m, route), [])
        try:
            dense = dense_route(bare, m)
        except ValueError:
            continue
        if dense.length_m < 0.9 * MIN_ROUTE_M:
            continue
        spec = replace(bare, scenarios=_scenarios(m, dense, rng, world, only, weights))
        kept, _dropped = scenarios_on_route(spec, dense)
        if only is not None and not kept:
            continue
        return replace(spec, scenarios=[k.scenario for k in kept])
    what = "" if only is None else f" with a scenario of {sorted(only)}"
    raise ValueError(f"no route{what} found on map {map_name!r} seed {map_seed} in "
                     f"{max_tries} tries")


def scenario_types(names: str) -> frozenset[str] | None:
    """The scenario types a comma list names ("all" or "": every type of the catalogue,
    returned as None: no restriction); an unknown name raises naming it and the known ones."""
    if names in ("", "all"):
        return None
    out = frozenset(n.strip() for n in names.split(",") if n.strip())
    unknown = sorted(out - set(SCENARIO_TYPES))
    if unknown or not out:
        raise ValueError(f"scenario types {unknown or names!r}: not in the catalogue "
                         f"({', '.join(sorted(SCENARIO_TYPES))})")
    return out


def type_weights(text: str) -> dict[str, float] | None:
    """Scenario type draw weights from a comma list `TYPE=WEIGHT,...` ("" gives None: every
    type alike). A type not named weighs 1; weight 0 leaves the type out. An unknown type, a
    weight that is not a number >= 0, or an item without `=` raises naming it."""
    if not text.strip():
        return None
    out: dict[str, float] = {}
    for item in (x.strip() for x in text.split(",") if x.strip()):
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq:
            raise ValueError(f"--type-weights item {item!r}: expected TYPE=WEIGHT")
        if name not in SCENARIO_TYPES:
            raise ValueError(f"--type-weights type {name!r}: not in the catalogue "
                             f"({', '.join(sorted(SCENARIO_TYPES))})")
        bad = ValueError(f"--type-weights {name}: weight {value.strip()!r} is not a number >= 0")
        try:
            w = float(value)
        except ValueError:
            raise bad from None
        if not (w >= 0 and math.isfinite(w)):
            raise bad
        out[name] = w
    return out


ONLY_TRIES = 200  # route draws per map when the scenario types are restricted
ONLY_MAPS = 8  # maps tried per route then (some maps fit no route with the types)


def generate_routes(n: int, seed: int, split: str = "train",
                    only: frozenset[str] | None = None,
                    weights: Mapping[str, float] | None = None) -> list[RouteSpec]:
    """`n` routes for `split` from `seed` (deterministic): maps cycle through MAP_MIX from a
    seeded offset, map seeds are drawn from SPLIT_SEEDS[split]; ids `"<split>-<seed>-<i>"`.
    With `only` (scenario type names, `scenario_types`), every route holds scenarios of those
    types alone, at least one: a map that fits none is passed over for the next of the mix
    (ONLY_MAPS at most per route). With `weights` (`type_weights`), each slot draws its type
    in proportion to them (1 for a type not named, 0 never). Without either the routes are as
    they always were."""
    _check_split(split)
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    split_i = SPLITS.index(split)
    rng = np.random.default_rng([int(seed), split_i])
    offset = int(rng.integers(len(MAP_MIX)))
    pool = SPLIT_SEEDS[split]
    out = []
    for i in range(n):
        map_name = MAP_MIX[(offset + i) % len(MAP_MIX)]
        map_seed = int(pool[int(rng.integers(len(pool)))])
        route_rng = np.random.default_rng([int(seed), split_i, i])
        route_id = f"{split}-{seed}-{i:03d}"
        if only is None:
            out.append(generate_route(route_id, map_name, map_seed, route_rng,
                                      weights=weights))
            continue
        for k in range(ONLY_MAPS):
            try:
                out.append(generate_route(route_id, MAP_MIX[(offset + i + k) % len(MAP_MIX)],
                                          map_seed, route_rng, ONLY_TRIES, only, weights))
                break
            except ValueError:
                map_seed = int(pool[int(route_rng.integers(len(pool)))])
        else:
            raise ValueError(f"route {route_id}: no map of {split!r} gave a route with a "
                             f"scenario of {sorted(only)} in {ONLY_MAPS} maps")
    return out


def builtin_routes(name: str) -> list[RouteSpec]:
    """The built-in set `name` (train / val / test / eval; sizes and seeds in BUILTIN_SETS)."""
    _check_split(name)
    n, seed = BUILTIN_SETS[name]
    return list(_builtin(name, n, seed))


@lru_cache(maxsize=4)
def _builtin(name: str, n: int, seed: int) -> tuple[RouteSpec, ...]:
    return tuple(generate_routes(n, seed, name))


__all__ = ["BUILTIN_SETS", "MAP_MIX", "SPLITS", "SPLIT_SEEDS", "WEATHER_FAMILIES",
           "builtin_routes", "generate_route", "generate_routes", "scenario_types", "type_weights"]
