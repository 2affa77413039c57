"""`drivecot-routes`: inspect and generate route files.

    drivecot-routes inspect FILE|train|val|test|eval  one JSON object describing the routes
    drivecot-routes generate --n N --seed S --out FILE [--split train] [--types T1,T2]
                             [--type-weights T1=W1,T2=W2]

Errors (a malformed file, a bad argument) print the message on stderr and exit with status 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from scenarios.route_file import RouteSpec, read_routes, write_routes
from scenarios.route_sets import (
    SPLITS,
    builtin_routes,
    generate_routes,
    scenario_types,
    type_weights,
)
from sim.sensors.weather import time_of_day

WEATHER_FIELDS = ("cloudiness", "precipitation", "precipitation_deposits", "wetness",
                  "sun_altitude_angle", "sun_azimuth_angle", "fog_density", "wind_intensity")


def route_summary(route: RouteSpec) -> dict[str, Any]:
    """A JSON-ready description of one route: id, town, waypoint count, weathers (percentage,
    main fields, time of day) and scenarios (name, type, trigger point, parameters)."""
    return {
        "id": route.id,
        "town": route.town,
        "num_waypoints": len(route.waypoints),
        "weathers": [{"route_percentage": pct, "time_of_day": time_of_day(w),
                      **{f: getattr(w, f) for f in WEATHER_FIELDS}} for pct, w in route.weathers],
        "num_scenarios": len(route.scenarios),
        "scenarios": [{"name": s.name, "type": s.type,
                       "trigger_point": dict(zip(("x", "y", "z", "yaw"), s.trigger_point,
                                                 strict=True)),
                       "params": {k: v.to_json() for k, v in s.params.items()}}
                      for s in route.scenarios],
    }


def inspect_file(path: str) -> dict[str, Any]:
    """The `inspect` JSON object of a route file, or of a built-in set by name (train / val /
    test / eval, as drivecot-generate and drivecot-eval take them), with the count of each
    scenario type."""
    routes = builtin_routes(path) if path in SPLITS and not Path(path).is_file() else \
        read_routes(path)
    types = Counter(s.type for r in routes for s in r.scenarios)
    return {"file": path, "num_routes": len(routes),
            "scenario_types": dict(sorted(types.items())),
            "routes": [route_summary(r) for r in routes]}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="drivecot-routes", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p_in = sub.add_parser("inspect", help="print one JSON object describing a route file")
    p_in.add_argument("file", help="a route file or a built-in set: train, val, test, eval")
    p_gen = sub.add_parser("generate", help="generate a route set into a route file")
    p_gen.add_argument("--n", type=int, required=True, help="number of routes")
    p_gen.add_argument("--seed", type=int, required=True, help="generator seed")
    p_gen.add_argument("--out", required=True, help="route file to write (.xml)")
    p_gen.add_argument("--split", default="train", choices=SPLITS,
                       help="which map seed pool (eval shares none with the others)")
    p_gen.add_argument("--types", default="all",
                       help="scenario types to place, a comma list (default: all); every "
                            "route then holds at least one of them and no other type")
    p_gen.add_argument("--type-weights", default="",
                       help="draw weights of the scenario types, a comma list TYPE=WEIGHT "
                            "(default: every type 1; 0 leaves a type out), e.g. "
                            "ControlLoss=0.2,InvadingTurn=3")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "inspect":
            print(json.dumps(inspect_file(args.file), indent=1))
        else:
            routes = generate_routes(args.n, args.seed, args.split, scenario_types(args.types),
                                     type_weights(args.type_weights))
            write_routes(args.out, routes)
            print(json.dumps({"out": args.out, "split": args.split, "seed": args.seed,
                              "num_routes": len(routes),
                              "num_scenarios": sum(len(r.scenarios) for r in routes)}))
    except (ValueError, OSError) as e:
        print(f"drivecot-routes: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
