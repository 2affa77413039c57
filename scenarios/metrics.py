"""Leaderboard-2.0 metrics: per-route RC / IS / DS, the per-route `results.json` and the summary
over routes.

Per route (leaderboard/utils/statistics_manager.py, REFERENCE.md section 4):
RC (%) is the route completion (100 when the route was completed); IS starts at 1.0 and
multiplies, per infraction, collisions_pedestrian 0.5, collisions_vehicle 0.6,
collisions_layout 0.65, red_light 0.7, stop_infraction 0.8, scenario_timeouts 0.7,
yield_emergency_vehicle_infractions 0.7, outside_route_lanes (1 - pct / 100) and each
min_speed_infractions (1 - 0.3 (1 - pct / 100)) with pct its `value`; route_dev,
vehicle_blocked and route_timeout end the route without a penalty. DS = RC x IS (0..100).
Global scores are means over routes; infractions per km are total counts over total km.

results.json (one per route; `validate_results` checks it; SCHEMA names the version):
{
  "schema": "drivecot.results/1",
  "route_id": str, "town": str, "seed": int, "driver": str,
  "scores": {"DS": float 0..100, "RC": float 0..100, "IS": float 0..1},
  "penalties": {kind: float multiplier 0..1 of all infractions of that kind},
  "infraction_counts": {kind: int},            # every kind of INFRACTION_KINDS, 0 if none
  "infractions": [{"kind": str, "t_s": float s, "xy": [x, y] m, "actors": [int ids],
                   "detail": str, "value": float | null}],
  "termination": one of TERMINATIONS,          # completed / route_dev / vehicle_blocked /
                                               # route_timeout / max_time
  "completed": bool,
  "duration_s": float (simulated s), "wall_s": float, "ticks": int,
  "route_length_m": float, "km_driven": float,
  "infractions_per_km": {kind: float},         # counts / max(km_driven, 0.001)
  "scenarios_left_out": [{"name": str, "type": str, "reason": str}],
                            # scenarios of the route that could not be placed (optional key)
  "failure_message": str,   # why the driver failed (termination agent_crashed; optional)
  "driver_stats": {name: int}  # ticks in which each of the driver's own safety layers acted,
                            # and "ticks" (optional: a driver with `stats()`, agent.driver)
}
summary (`summarize`):
{"schema": "drivecot.summary/1", "n_routes": int, "DS": mean, "RC": mean, "IS": mean,
 "km_driven": total km, "duration_s": total s, "infraction_counts": {kind: total},
 "infractions_per_km": {kind: total count / max(total km, 0.001)},
 "terminations": {reason: count}, "routes": [route ids]}
(`validate_summary` checks it).
"""

from __future__ import annotations

from collections.abc import Sequence

from scenarios.criteria import (
    COLLISION_LAYOUT,
    COLLISION_PEDESTRIAN,
    COLLISION_VEHICLE,
    INFRACTION_KINDS,
    MIN_SPEED,
    OUTSIDE_ROUTE,
    RED_LIGHT,
    SCENARIO_TIMEOUT,
    STOP_SIGN,
    TERMINATIONS,
    YIELD_EMERGENCY,
    Infraction,
)

SCHEMA = "drivecot.results/1"
SUMMARY_SCHEMA = "drivecot.summary/1"
MIN_KM = 0.001

PENALTY: dict[str, float] = {
    COLLISION_PEDESTRIAN: 0.5,
    COLLISION_VEHICLE: 0.6,
    COLLISION_LAYOUT: 0.65,
    RED_LIGHT: 0.7,
    STOP_SIGN: 0.8,
    SCENARIO_TIMEOUT: 0.7,
    YIELD_EMERGENCY: 0.7,
}


def penalty_of(x: Infraction) -> float:
    """The IS multiplier of one infraction (1.0 for kinds without a penalty)."""
    if x.kind in PENALTY:
        return PENALTY[x.kind]
    if x.kind == OUTSIDE_ROUTE:
        return max(0.0, 1.0 - float(x.value or 0.0) / 100.0)
    if x.kind == MIN_SPEED:
        return 1.0 - 0.3 * (1.0 - min(100.0, float(x.value or 0.0)) / 100.0)
    return 1.0


def route_scores(infractions: Sequence[Infraction], rc: float, completed: bool) -> dict:
    """Scores of one route: {"DS", "RC", "IS", "penalties": {kind: multiplier},
    "infraction_counts": {kind: n}}. rc in %; completed routes get RC = 100."""
    rc = 100.0 if completed else min(max(float(rc), 0.0), 100.0)
    penalties = dict.fromkeys(INFRACTION_KINDS, 1.0)
    counts = dict.fromkeys(INFRACTION_KINDS, 0)
    score = 1.0
    for x in infractions:
        p = penalty_of(x)
        score *= p
        penalties[x.kind] = penalties.get(x.kind, 1.0) * p
        counts[x.kind] = counts.get(x.kind, 0) + 1
    return {"DS": rc * score, "RC": rc, "IS": score, "penalties": penalties,
            "infraction_counts": counts}


def route_results(route_id: str, town: str, seed: int, driver: str,
                  infractions: Sequence[Infraction], rc: float, termination: str,
                  duration_s: float, wall_s: float, ticks: int, route_length_m: float,
                  driven_m: float, left_out: Sequence[dict] = (), failure: str = "") -> dict:
    """The results.json object of one route (schema in the module docstring); left_out: the
    scenarios that could not be placed, {"name", "type", "reason"} each; failure: why the
    driver failed (termination agent_crashed), as the leaderboard's crash message."""
    completed = termination == "completed"
    s = route_scores(infractions, rc, completed)
    km = driven_m / 1000.0
    return {
        "schema": SCHEMA, "route_id": str(route_id), "town": str(town), "seed": int(seed),
        "driver": str(driver),
        "scores": {"DS": s["DS"], "RC": s["RC"], "IS": s["IS"]},
        "penalties": s["penalties"], "infraction_counts": s["infraction_counts"],
        "infractions": [x.to_dict() for x in infractions],
        "termination": termination, "completed": completed,
        "duration_s": round(float(duration_s), 3), "wall_s": round(float(wall_s), 3),
        "ticks": int(ticks), "route_length_m": round(float(route_length_m), 3),
        "km_driven": round(km, 6),
        "infractions_per_km": {k: n / max(km, MIN_KM) for k, n in s["infraction_counts"].items()},
        "scenarios_left_out": [dict(x) for x in left_out],
        **({FAILURE_KEY: str(failure)} if failure else {}),
    }


_TOP = {"schema": str, "route_id": str, "town": str, "seed": int, "driver": str,
        "scores": dict, "penalties": dict, "infraction_counts": dict, "infractions": list,
        "termination": str, "completed": bool, "duration_s": float, "wall_s": float,
        "ticks": int, "route_length_m": float, "km_driven": float,
        "infractions_per_km": dict}
_INF = {"kind": str, "t_s": float, "xy": list, "actors": list, "detail": str}
LEFT_OUT_KEY = "scenarios_left_out"
FAILURE_KEY = "failure_message"
DRIVER_STATS_KEY = "driver_stats"
_LEFT_OUT = ("name", "type", "reason")


def _check_type(where: str, v, t: type, what: str = "results") -> None:
    ok = isinstance(v, t) and not (t in (int, float) and isinstance(v, bool))
    if t is float:
        ok = isinstance(v, int | float) and not isinstance(v, bool)
    if not ok:
        raise ValueError(f"{what}: {where} = {v!r} must be {t.__name__}")


def validate_results(d: dict) -> None:
    """Raise ValueError naming the first field that does not follow the results schema."""
    for k, t in _TOP.items():
        if k not in d:
            raise ValueError(f"results: missing key {k!r}")
        _check_type(k, d[k], t)
    extra = set(d) - set(_TOP) - {LEFT_OUT_KEY, FAILURE_KEY, DRIVER_STATS_KEY}
    if extra:
        raise ValueError(f"results: unknown keys {sorted(extra)}")
    stats = d.get(DRIVER_STATS_KEY, {})
    if not isinstance(stats, dict) or not all(
            isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) and v >= 0
            for k, v in stats.items()):
        raise ValueError(f"results: {DRIVER_STATS_KEY} = {stats!r} must map names to counts "
                         f">= 0")
    if not isinstance(d.get(FAILURE_KEY, ""), str):
        raise ValueError(f"results: {FAILURE_KEY} = {d[FAILURE_KEY]!r} must be a string")
    for i, x in enumerate(d.get(LEFT_OUT_KEY, [])):
        if not isinstance(x, dict) or set(x) != set(_LEFT_OUT) or not all(
                isinstance(x[k], str) for k in _LEFT_OUT):
            raise ValueError(f"results: {LEFT_OUT_KEY}[{i}] = {x!r} must be an object of "
                             f"strings {list(_LEFT_OUT)}")
    if d["schema"] != SCHEMA:
        raise ValueError(f"results: schema {d['schema']!r} is not {SCHEMA!r}")
    for k in ("DS", "RC", "IS"):
        _check_type(f"scores.{k}", d["scores"].get(k), float)
    if not (0 <= d["scores"]["RC"] <= 100 and 0 <= d["scores"]["IS"] <= 1
            and 0 <= d["scores"]["DS"] <= 100):
        raise ValueError(f"results: scores out of range: {d['scores']}")
    if d["termination"] not in TERMINATIONS:
        raise ValueError(f"results: termination {d['termination']!r} not in {TERMINATIONS}")
    for name in ("penalties", "infraction_counts", "infractions_per_km"):
        missing = set(INFRACTION_KINDS) - set(d[name])
        if missing:
            raise ValueError(f"results: {name} lacks kinds {sorted(missing)}")
    for i, x in enumerate(d["infractions"]):
        for k, t in _INF.items():
            if k not in x:
                raise ValueError(f"results: infractions[{i}] missing {k!r}")
            _check_type(f"infractions[{i}].{k}", x[k], t)
        if x["kind"] not in INFRACTION_KINDS:
            raise ValueError(f"results: infractions[{i}].kind {x['kind']!r} unknown")
        if len(x["xy"]) != 2:
            raise ValueError(f"results: infractions[{i}].xy must be [x, y]")
        if x.get("value") is not None:
            _check_type(f"infractions[{i}].value", x["value"], float)
    if sum(d["infraction_counts"].values()) != len(d["infractions"]):
        raise ValueError("results: infraction_counts do not add up to the infractions")


_SUMMARY = {"schema": str, "n_routes": int, "DS": float, "RC": float, "IS": float,
            "km_driven": float, "duration_s": float, "infraction_counts": dict,
            "infractions_per_km": dict, "terminations": dict, "routes": list}


def validate_summary(d: dict) -> None:
    """Raise ValueError naming the first field that does not follow the summary schema."""
    if not isinstance(d, dict):
        raise ValueError(f"summary: must be an object, not {d!r}")
    for k, t in _SUMMARY.items():
        if k not in d:
            raise ValueError(f"summary: missing key {k!r}")
        _check_type(k, d[k], t, "summary")
    extra = set(d) - set(_SUMMARY)
    if extra:
        raise ValueError(f"summary: unknown keys {sorted(extra)}")
    if d["schema"] != SUMMARY_SCHEMA:
        raise ValueError(f"summary: schema {d['schema']!r} is not {SUMMARY_SCHEMA!r}")
    if not (0 <= d["RC"] <= 100 and 0 <= d["IS"] <= 1 and 0 <= d["DS"] <= 100):
        raise ValueError(f"summary: scores out of range: DS {d['DS']}, RC {d['RC']}, "
                         f"IS {d['IS']}")
    for name in ("infraction_counts", "infractions_per_km"):
        missing = set(INFRACTION_KINDS) - set(d[name])
        if missing:
            raise ValueError(f"summary: {name} lacks kinds {sorted(missing)}")
        for k, v in d[name].items():
            _check_type(f"{name}.{k}", v, int if name == "infraction_counts" else float,
                        "summary")
    for k, v in d["terminations"].items():
        if k not in TERMINATIONS:
            raise ValueError(f"summary: termination {k!r} not in {TERMINATIONS}")
        _check_type(f"terminations.{k}", v, int, "summary")
    if sum(d["terminations"].values()) != d["n_routes"] or len(d["routes"]) != d["n_routes"]:
        raise ValueError("summary: terminations / routes do not add up to n_routes")


def summarize(results: Sequence[dict]) -> dict:
    """Global scores over route results (schema in the module docstring)."""
    n = len(results)
    km = sum(r["km_driven"] for r in results)
    counts = dict.fromkeys(INFRACTION_KINDS, 0)
    terms: dict[str, int] = {}
    for r in results:
        for k, c in r["infraction_counts"].items():
            counts[k] = counts.get(k, 0) + c
        terms[r["termination"]] = terms.get(r["termination"], 0) + 1

    def mean(key: str) -> float:
        return sum(r["scores"][key] for r in results) / n if n else 0.0

    return {"schema": SUMMARY_SCHEMA, "n_routes": n, "DS": mean("DS"), "RC": mean("RC"),
            "IS": mean("IS"), "km_driven": km,
            "duration_s": sum(r["duration_s"] for r in results),
            "infraction_counts": counts,
            "infractions_per_km": {k: c / max(km, MIN_KM) for k, c in counts.items()},
            "terminations": terms, "routes": [r["route_id"] for r in results]}
