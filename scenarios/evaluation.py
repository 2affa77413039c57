"""Closed-loop evaluation over a route set: when each scenario was active, the attribution of
infractions to scenarios, the evaluation summary (the leaderboard's global scores plus per route
and per scenario type results), its validator and its markdown table.

Attribution: `ScenarioActivity` is a route-runner step hook (`run_route(on_step=...)`) that
notes, for each scenario of the run, when it started (its trigger time) and when it finished
(None while it runs). An infraction at time t belongs to the scenario active then (started at or
before t, not finished before t - GRACE_S; the latest started when several are), or to none.
The route-level kinds reported once at the end (outside_route_lanes, min_speed_infractions)
belong to none.

Summary (`eval_summary`, `validate_eval_summary`; summary.json of drivecot-eval):
{
  "schema": "drivecot.eval/2", "driver": str, "routes_source": str, "seed": int (the first
  repetition's world seed), "repetitions": int (runs of each route: seeds seed .. seed + n - 1;
  with n > 1 each run is a "route" of its own, id "<route id>_rep<k>", as the leaderboard's),
  "global": scenarios.metrics.summarize over every planned route (means of DS / RC / IS,
            infraction counts and per km over the total km, terminations; a route that
            crashed counts with termination "crashed", RC 0, DS 0),
  "routes": [{"route_id", "town", "DS", "RC", "IS", "termination", "km_driven",
              "duration_s" (simulated s), "wall_s", "scenario_types": [type per scenario
              that ran, in route order], "infraction_counts": {kind: n} (every kind),
              "infractions": [{"kind", "t_s", "scenario": type | null}],
              "results": path of the route's results.json relative to the summary}],
  "scenario_types": {type: {"routes": n routes with it, "DS" / "RC" / "IS": means over those
                     routes, "infraction_counts": {kind: n attributed to it} (every kind)}},
  "unattributed_infraction_counts": {kind: n} (every kind),
  "failed": [{"route_id", "error"}],         # routes whose job raised (why they crashed)
  "scenarios_left_out": [{"route_id", "name", "type", "reason"}], # scenarios of the routes
                                             # that could not be placed (results.json's)
  "driver_stats": {name: int},               # results.json's driver_stats summed over the
                                             # routes that have them (optional)
  "incomplete": {"done": int, "planned": int} # only while routes are still to run
}
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scenarios.criteria import INFRACTION_KINDS, MIN_SPEED, OUTSIDE_ROUTE
from scenarios.metrics import DRIVER_STATS_KEY, LEFT_OUT_KEY, summarize, validate_summary

EVAL_SCHEMA = "drivecot.eval/2"  # 2: "repetitions"
GRACE_S = 0.1  # an infraction this long after its scenario finished still counts for it
ROUTE_LEVEL = (OUTSIDE_ROUTE, MIN_SPEED)


def scenario_type(sc) -> str:
    """A scenario object's type name (its TYPE, else its class name)."""
    return str(getattr(sc, "TYPE", "") or type(sc).__name__)


class ScenarioActivity:
    """Step hook noting when each scenario of a run was active (module docstring)."""

    def __init__(self) -> None:
        self.types: list[str] = []
        self.start: list[float | None] = []
        self.end: list[float | None] = []

    def __call__(self, world, driver, scenarios, control) -> bool:
        if len(self.types) != len(scenarios):
            self.types = [scenario_type(sc) for sc in scenarios]
            self.start = [None] * len(scenarios)
            self.end = [None] * len(scenarios)
        for i, sc in enumerate(scenarios):
            if self.start[i] is None and getattr(sc, "triggered", False):
                t0 = getattr(sc, "t_trigger", None)
                self.start[i] = float(world.t if t0 is None else t0)
            if self.start[i] is not None and self.end[i] is None and getattr(sc, "finished",
                                                                             False):
                self.end[i] = float(world.t)
        return False

    def active_at(self, t_s: float) -> str | None:
        """The type of the scenario active at `t_s` s (the latest started), None if none."""
        best: tuple[float, str] | None = None
        for typ, t0, t1 in zip(self.types, self.start, self.end, strict=True):
            if t0 is None or t0 > t_s + 1e-9 or (t1 is not None and t_s > t1 + GRACE_S):
                continue
            if best is None or t0 >= best[0]:
                best = (t0, typ)
        return None if best is None else best[1]

    def attribute(self, infractions: Sequence[dict]) -> list[str | None]:
        """The scenario type (or None) of each results.json infraction."""
        return [None if x["kind"] in ROUTE_LEVEL else self.active_at(float(x["t_s"]))
                for x in infractions]


@dataclass(frozen=True)
class RouteOutcome:
    """One evaluated route: its results.json object, the types of its scenarios (route order),
    the scenario type of each infraction (None: unattributed) and the results.json path
    relative to the evaluation folder."""

    results: dict
    scenario_types: tuple[str, ...]
    infraction_scenarios: tuple[str | None, ...]
    results_path: str
    cot_on_policy: dict | None = None  # a shadow expert's per-head agreement (drivecot-eval)

    @staticmethod
    def of(results: dict, activity: ScenarioActivity, results_path: str) -> RouteOutcome:
        return RouteOutcome(results, tuple(activity.types),
                            tuple(activity.attribute(results["infractions"])), results_path)

    def entry(self) -> dict:
        """This route's entry of the summary's "routes"."""
        r = self.results
        return {"route_id": r["route_id"], "town": r["town"], **r["scores"],
                "termination": r["termination"], "km_driven": r["km_driven"],
                "duration_s": r["duration_s"], "wall_s": r["wall_s"],
                "scenario_types": list(self.scenario_types),
                "infraction_counts": dict(r["infraction_counts"]),
                "infractions": [{"kind": x["kind"], "t_s": x["t_s"], "scenario": s}
                                for x, s in zip(r["infractions"], self.infraction_scenarios,
                                                strict=True)],
                "results": self.results_path}


def _mean(rows: Sequence[dict], key: str) -> float:
    return sum(r[key] for r in rows) / len(rows) if rows else 0.0


def eval_summary(outcomes: Sequence[RouteOutcome], driver: str, routes_source: str, seed: int,
                 failed: Sequence[tuple[str, str]] = (), repetitions: int = 1) -> dict:
    """The evaluation summary (module docstring); `failed`: (route id, error) pairs."""
    routes = [o.entry() for o in outcomes]
    per_type: dict[str, dict] = {}
    unattributed = dict.fromkeys(INFRACTION_KINDS, 0)
    for o, entry in zip(outcomes, routes, strict=True):
        for typ in dict.fromkeys(o.scenario_types):
            per_type.setdefault(typ, {"rows": [], "infraction_counts": dict.fromkeys(
                INFRACTION_KINDS, 0)})["rows"].append(entry)
        for x in entry["infractions"]:
            if x["scenario"] is None:
                unattributed[x["kind"]] += 1
            else:
                per_type[x["scenario"]]["infraction_counts"][x["kind"]] += 1
    types = {typ: {"routes": len(v["rows"]), **{k: _mean(v["rows"], k) for k in ("DS", "RC",
                                                                                   "IS")},
                   "infraction_counts": v["infraction_counts"]}
             for typ, v in sorted(per_type.items())}
    stats: dict[str, int] = {}
    for o in outcomes:
        for k, v in o.results.get(DRIVER_STATS_KEY, {}).items():
            stats[k] = stats.get(k, 0) + v
    return {"schema": EVAL_SCHEMA, "driver": str(driver), "routes_source": str(routes_source),
            "seed": int(seed), "repetitions": int(repetitions),
            "global": summarize([o.results for o in outcomes]),
            "routes": routes, "scenario_types": types,
            "unattributed_infraction_counts": unattributed,
            "failed": [{"route_id": str(i), "error": str(e)} for i, e in failed],
            LEFT_OUT_KEY: [{"route_id": o.results["route_id"], **x} for o in outcomes
                           for x in o.results.get(LEFT_OUT_KEY, [])],
            **({DRIVER_STATS_KEY: stats} if stats else {})}


_TOP = {"schema": str, "driver": str, "routes_source": str, "seed": int, "repetitions": int,
        "global": dict, "routes": list, "scenario_types": dict,
        "unattributed_infraction_counts": dict, "failed": list}
_OPTIONAL = {"cot_on_policy": dict, LEFT_OUT_KEY: list, "incomplete": dict,
             DRIVER_STATS_KEY: dict}
_ROUTE = {"route_id": str, "town": str, "DS": float, "RC": float, "IS": float,
          "termination": str, "km_driven": float, "duration_s": float, "wall_s": float,
          "scenario_types": list, "infraction_counts": dict, "infractions": list,
          "results": str}
_TYPE = {"routes": int, "DS": float, "RC": float, "IS": float, "infraction_counts": dict}


def _check(where: str, d: dict, fields: dict[str, type]) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"eval summary: {where} must be an object, not {d!r}")
    for k, t in fields.items():
        if k not in d:
            raise ValueError(f"eval summary: {where} missing key {k!r}")
        v = d[k]
        ok = isinstance(v, int | float) if t is float else isinstance(v, t)
        if not ok or (t in (int, float) and isinstance(v, bool)):
            raise ValueError(f"eval summary: {where}.{k} = {v!r} must be {t.__name__}")
    extra = set(d) - set(fields)
    if extra:
        raise ValueError(f"eval summary: {where} has unknown keys {sorted(extra)}")


def _check_counts(where: str, counts: dict) -> None:
    if set(counts) != set(INFRACTION_KINDS) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in counts.values()):
        raise ValueError(f"eval summary: {where} must give a count >= 0 for every kind of "
                         f"{INFRACTION_KINDS}, got {counts!r}")


def validate_eval_summary(d: dict) -> None:
    """Raise ValueError naming the first field that does not follow the summary schema
    (module docstring), or a total that does not add up."""
    _check("summary", {k: v for k, v in d.items() if k not in _OPTIONAL}, _TOP)
    for k, t in _OPTIONAL.items():
        if k in d and not isinstance(d[k], t):
            raise ValueError(f"eval summary: {k} = {d[k]!r} must be {t.__name__}")
    if d["schema"] != EVAL_SCHEMA:
        raise ValueError(f"eval summary: schema {d['schema']!r} is not {EVAL_SCHEMA!r}")
    validate_summary(d["global"])
    if [r.get("route_id") for r in d["routes"]] != d["global"]["routes"]:
        raise ValueError("eval summary: routes differ from global.routes")
    total = dict.fromkeys(INFRACTION_KINDS, 0)
    for i, r in enumerate(d["routes"]):
        _check(f"routes[{i}]", r, _ROUTE)
        _check_counts(f"routes[{i}].infraction_counts", r["infraction_counts"])
        for j, x in enumerate(r["infractions"]):
            _check(f"routes[{i}].infractions[{j}]", x,
                   {"kind": str, "t_s": float, "scenario": object})
            if x["kind"] not in INFRACTION_KINDS or not (
                    x["scenario"] is None or x["scenario"] in r["scenario_types"]):
                raise ValueError(f"eval summary: routes[{i}].infractions[{j}] = {x!r}: unknown "
                                 "kind or a scenario the route did not run")
            total[x["kind"]] += 1
        if sum(r["infraction_counts"].values()) != len(r["infractions"]):
            raise ValueError(f"eval summary: routes[{i}] infraction_counts do not add up")
        if not all(math.isfinite(r[k]) for k in ("DS", "RC", "IS")):
            raise ValueError(f"eval summary: routes[{i}] has a non-finite score")
    for typ, v in d["scenario_types"].items():
        _check(f"scenario_types[{typ!r}]", v, _TYPE)
        _check_counts(f"scenario_types[{typ!r}].infraction_counts", v["infraction_counts"])
    _check_counts("unattributed_infraction_counts", d["unattributed_infraction_counts"])
    for k in INFRACTION_KINDS:
        n = d["unattributed_infraction_counts"][k] + sum(
            v["infraction_counts"][k] for v in d["scenario_types"].values())
        if not n == total[k] == d["global"]["infraction_counts"][k]:
            raise ValueError(f"eval summary: {k} counts do not add up (routes {total[k]}, "
                             f"attributed + unattributed {n}, global "
                             f"{d['global']['infraction_counts'][k]})")
    for i, f in enumerate(d["failed"]):
        _check(f"failed[{i}]", f, {"route_id": str, "error": str})
    for i, x in enumerate(d.get(LEFT_OUT_KEY, [])):
        _check(f"{LEFT_OUT_KEY}[{i}]", x, {"route_id": str, "name": str, "type": str,
                                           "reason": str})


def _table(header: Sequence[str], rows: Sequence[Sequence]) -> list[str]:
    def cell(v) -> str:
        return f"{v:.2f}" if isinstance(v, float) else str(v)

    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(cell(v) for v in row) + " |" for row in rows)]


def _counts_text(counts: dict) -> str:
    return ", ".join(f"{k} {n}" for k, n in counts.items() if n) or "-"


def _seeds_text(d: dict) -> str:
    n, s = d["repetitions"], d["seed"]
    return f"seed {s}" if n == 1 else f"{n} repetitions of each route (seeds {s}-{s + n - 1})"


def summary_markdown(d: dict) -> str:
    """The summary as markdown tables: global DS / RC / IS, per route, infractions per km by
    kind, per scenario type."""
    g = d["global"]
    partial = d.get("incomplete")
    lines = [f"# Closed-loop evaluation: `{d['driver']}` on `{d['routes_source']}`", "",
             *([f"**Incomplete: {partial['done']} of {partial['planned']} routes done; the "
                f"scores are of those.**", ""] if partial else []),
             f"{g['n_routes']} routes, {g['km_driven']:.2f} km, {g['duration_s']:.0f} simulated "
             f"s, {_seeds_text(d)}; failed: {len(d['failed'])}.", "",
             *_table(("DS", "RC", "IS"), [(g["DS"], g["RC"], g["IS"])]), "", "## Routes", "",
             *_table(("route", "town", "DS", "RC", "IS", "termination", "km", "infractions"),
                     [(r["route_id"], r["town"], r["DS"], r["RC"], r["IS"], r["termination"],
                       r["km_driven"], _counts_text(r["infraction_counts"]))
                      for r in d["routes"]]),
             "", "## Infractions per km", "",
             *_table(("kind", "count", "per km"),
                     [(k, g["infraction_counts"][k], g["infractions_per_km"][k])
                      for k in INFRACTION_KINDS]),
             "", "## Scenario types", "",
             "Means over the routes that contain the type; infractions attributed to the "
             "scenario active at the time.", "",
             *_table(("type", "routes", "DS", "RC", "IS", "infractions"),
                     [(t, v["routes"], v["DS"], v["RC"], v["IS"],
                       _counts_text(v["infraction_counts"]))
                      for t, v in d["scenario_types"].items()]),
             "", f"Unattributed infractions: {_counts_text(d['unattributed_infraction_counts'])}"]
    if "cot_on_policy" in d:
        lines += ["", "## CoT heads on policy (the expert in shadow as truth)", "",
                  "Precision / recall of the driver's binary CoT heads against the expert's, "
                  "every tick, at rest and moving.", "",
                  *_table(("head", "rest P", "rest R", "moving P", "moving R", "all P",
                           "all R", "rest tp/fp/fn"),
                          [(h, *(v[s][m] if v[s][m] is not None else "-"
                                 for s in ("rest", "moving", "all")
                                 for m in ("precision", "recall")),
                            "/".join(str(v["rest"][k]) for k in ("tp", "fp", "fn")))
                           for h, v in d["cot_on_policy"].items()])]
    stats = d.get(DRIVER_STATS_KEY, {})
    if stats:
        ticks = stats.get("ticks", 0)
        lines += ["", "## The driver's safety layers", "",
                  "Ticks in which each layer acted, over all routes.", "",
                  *_table(("layer", "ticks", "share of ticks"),
                          [(k, n, f"{100.0 * n / ticks:.2f} %" if ticks else "-")
                           for k, n in stats.items() if k != "ticks"])]
    if d.get(LEFT_OUT_KEY):
        lines += ["", "## Scenarios left out", "",
                  "Scenarios of the route file that could not be placed; their routes ran "
                  "without them.", "",
                  *_table(("route", "scenario", "type", "reason"),
                          [(x["route_id"], x["name"], x["type"], x["reason"])
                           for x in d[LEFT_OUT_KEY]])]
    if d["failed"]:
        lines += ["", "## Failed routes", "",
                  *(f"- {f['route_id']}: {(f['error'].strip().splitlines() or [''])[-1]}"
                    for f in d["failed"])]
    return "\n".join(lines) + "\n"


__all__ = ["EVAL_SCHEMA", "RouteOutcome", "ScenarioActivity", "eval_summary", "scenario_type",
           "summary_markdown", "validate_eval_summary"]
