"""`drivecot-eval`: closed-loop evaluation of a driver on a route set with leaderboard metrics.

    drivecot-eval --agent expert|idm|follower|file:AGENT.py|ckpt:PATH|module:Class
                  --routes eval|train|val|test|FILE.xml --out DIR [--workers N]
                  [--backend process|ray] [--video] [--route-ids ID ...] [--seed S]
                  [--repetitions N]

One job per route and repetition (dataset.backends.run_all: inline for one worker, a process
pool, or Ray tasks), each running `scenarios.runner.run_spec` with a fresh driver and writing
DIR/routes/<route id>/results.json (scenarios.metrics' schema) and run_log.npz, plus run.mp4
with --video (scenarios.replay.render_video: top-down view, front camera and the CoT decision
when the driver gives one). Then DIR/summary.json (scenarios.evaluation's schema: global means,
infractions per km by kind, per route, per scenario type) and DIR/summary.md (the tables). A
route whose job raises (the simulation failed) is listed under "failed", makes the exit
status 1 and still counts in the global means, as the leaderboard divides by every planned
route: termination "crashed", RC 0, DS 0 (`crashed_outcome`). A driver that raises, or whose
set-up or step outlasts --timeout (the leaderboard's watchdog, default 300 s), ends its route
as the leaderboard ends an agent that crashed: termination "agent_crashed", scored on what it
drove until then, its error in results.json's "failure_message"; the exit status is 1. As the
leaderboard's --repetitions: with N > 1 every route runs N times, repetition k with world seed
S + k, each a route of its own, "<route id>_rep<k>" (its folder and its results' route_id), and
the global scores are means over all of them (a route's DS moves by 10-20 points between world
seeds, so one seed is a noisy measure of a driver).

Resume: DIR/plan.json records what was asked (agent, its config, seed, repetitions, the
routes' digest, the job options); a rerun with the same arguments keeps every route that has
its routes/<id>/outcome.json (written last) and runs the rest (crashed ones again), and one
planned differently is refused, naming the field. summary.json is rewritten as routes finish,
with "incomplete": {"done", "planned"} until the last one.

The expert in shadow (expert.shadow, off with --no-shadow): a driver that exposes a CoT
(`last_cot`, e.g. ckpt:) drives while the expert steps beside it on the same world; every
tick its CoT is compared with the expert's, per binary head, at rest and moving. Each route
writes routes/<id>/cot_on_policy.json and summary.json gets "cot_on_policy" (head -> rest /
moving / all -> tp, fp, fn, tn, precision, recall), summary.md its table.

Drivers (`make_eval_driver`): a name of scenarios.runner.DRIVERS (expert: privileged, the
rule-based expert; idm: pure pursuit + IDM, ignores lights, signs and pedestrians; follower),
"file:AGENT.py" a leaderboard-style agent file (scenarios.agent_api; --agent-config is passed
to its setup), "module:Class" a Driver class or a leaderboard-style agent class, and
"ckpt:PATH" the trained model (agent.driver:CheckpointDriver(PATH), imported only then).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path

from dataset.backends import BACKENDS, run_all
from dataset.shards import atomic_write
from expert.shadow import HeadAgreement, ShadowExpert, merge
from scenarios.agent_api import Track
from scenarios.agent_driver import AgentDriver
from scenarios.criteria import AGENT_CRASHED, CRASHED, CriteriaConfig
from scenarios.deadline import LEADERBOARD_TIMEOUT_S
from scenarios.driver_spec import DriverSpecError, make_eval_driver
from scenarios.evaluation import (
    RouteOutcome,
    ScenarioActivity,
    eval_summary,
    summary_markdown,
    validate_eval_summary,
)
from scenarios.metrics import route_results
from scenarios.route_file import RouteSpec, read_routes, routes_to_xml
from scenarios.route_sets import SPLITS, builtin_routes
from scenarios.runner import (
    DRIVERS,
    RESULTS_NAME,
    ROUTE_PEDESTRIANS,
    ROUTE_VEHICLES,
    run_spec,
)

SUMMARY_NAME = "summary.json"
ON_POLICY_NAME = "cot_on_policy.json"
OUTCOME_NAME = "outcome.json"  # a route's outcome, written last: the route is done
PLAN_NAME = "plan.json"
TABLE_NAME = "summary.md"
VIDEO_NAME = "run.mp4"


@dataclass(frozen=True)
class EvalJob:
    """One route to evaluate (picklable: workers build their own driver). Paths absolute."""

    spec: RouteSpec
    agent: str
    agent_config: str
    out: str
    seed: int = 0
    vehicles: int = ROUTE_VEHICLES
    pedestrians: int = ROUTE_PEDESTRIANS
    blocked_s: float = 180.0
    max_s: float | None = None
    video: bool = False
    video_every: int = 2
    repetition: int | None = None  # k of "<route id>_rep<k>"; None: the only run
    timeout_s: float = LEADERBOARD_TIMEOUT_S  # the watchdog on the driver's set-up and steps
    track: str = Track.SENSORS.value  # the leaderboard track of a leaderboard agent
    shadow: bool = True  # the expert in shadow of a CoT driver: per-head on-policy agreement

    @property
    def route_id(self) -> str:
        """The id of this run in the results (module docstring)."""
        rid = str(self.spec.id)
        return rid if self.repetition is None else f"{rid}_rep{self.repetition}"


def run_eval_job(job: EvalJob) -> RouteOutcome:
    """Run one route (module docstring); the driver is destroyed afterwards if it can be."""
    rel = Path("routes") / job.route_id
    out = Path(job.out) / rel
    driver = make_eval_driver(job.agent, job.agent_config, Track(job.track))
    agreement = None
    if job.shadow and hasattr(driver, "last_cot") and job.agent != "expert":
        agreement = HeadAgreement()
        driver = ShadowExpert(driver, label="driver", agreement=agreement)
    activity = ScenarioActivity()
    try:
        res = run_spec(job.spec, driver, job.seed, out, vehicles=job.vehicles,
                       pedestrians=job.pedestrians,
                       criteria_config=CriteriaConfig(blocked_s=job.blocked_s), max_s=job.max_s,
                       driver_name=job.agent, on_step=activity, route_id=job.route_id,
                       driver_timeout_s=job.timeout_s)
    finally:
        destroy = getattr(driver, "destroy", None)
        if callable(destroy):
            destroy()
    if job.video:
        from scenarios.replay import render_video  # lazy: cv2 video writing only with --video

        render_video(res.log_path, out / VIDEO_NAME, "front", every=job.video_every)
    outcome = RouteOutcome.of(res.results, activity, str(rel / res.results_path.name))
    if agreement is not None:
        (out / ON_POLICY_NAME).write_text(json.dumps(agreement.to_dict(), indent=1))
        outcome = replace(outcome, cot_on_policy=agreement.to_dict())
    _keep(outcome, out)
    return outcome


def _keep(outcome: RouteOutcome, route_dir: Path) -> None:
    """Write the route's outcome (routes/<id>/outcome.json, last: the route is done)."""
    d = {"results": outcome.results_path, "scenario_types": list(outcome.scenario_types),
         "infraction_scenarios": list(outcome.infraction_scenarios),
         "cot_on_policy": outcome.cot_on_policy}
    with atomic_write(route_dir / OUTCOME_NAME) as tmp:
        tmp.write_text(json.dumps(d, indent=1))


def _kept(out: Path, route_id: str) -> RouteOutcome | None:
    """The outcome of a route an earlier run of this evaluation finished, None if none."""
    path = out / "routes" / route_id / OUTCOME_NAME
    if not path.exists():
        return None
    d = json.loads(path.read_text())
    results = json.loads((out / d["results"]).read_text())
    return RouteOutcome(results, tuple(d["scenario_types"]), tuple(d["infraction_scenarios"]),
                        d["results"], d["cot_on_policy"])


def crashed_outcome(job: EvalJob) -> RouteOutcome:
    """The outcome of a route whose job raised, scored as the leaderboard scores a crashed
    route (its statistics without criteria: RC 0, no penalty, DS 0), its results.json written
    over whatever an earlier run left; it counts in the global means, which are over every
    planned route."""
    rel = Path("routes") / job.route_id / RESULTS_NAME
    results = route_results(job.route_id, job.spec.town, job.seed, job.agent, [], 0.0, CRASHED,
                            0.0, 0.0, 0, 0.0, 0.0)
    path = Path(job.out) / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=1))
    return RouteOutcome(results, (), (), str(rel))


def _check_plan(out: Path, plan: dict) -> None:
    """Record the evaluation's plan; refuse to resume one planned differently, naming the
    field (as drivecot-generate does)."""
    path = out / PLAN_NAME
    plan = json.loads(json.dumps(plan))
    if path.exists():
        old = json.loads(path.read_text())
        diff = [k for k in sorted(set(old) | set(plan)) if old.get(k) != plan.get(k)]
        if diff:
            k = diff[0]
            raise SystemExit(f"drivecot-eval: {out} holds an evaluation planned differently "
                             f"({k}: {old.get(k)!r} -> {plan.get(k)!r}); use another --out")
        return
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(plan, indent=1))


def load_routes(source: str) -> list[RouteSpec]:
    """A built-in route set (scenarios.route_sets.SPLITS) or a route file's routes."""
    if source in SPLITS:
        return builtin_routes(source)
    if not Path(source).is_file():
        raise DriverSpecError(f"--routes {source!r} is neither a built-in set "
                              f"({', '.join(SPLITS)}) nor a route file")
    return read_routes(source)


def evaluate(specs: list[RouteSpec], agent: str, out: Path, routes_source: str,
             workers: int = 1, backend: str = "process", address: str | None = None,
             agent_config: str = "", stream=None, seed: int = 0, repetitions: int = 1,
             **job_kw) -> dict:
    """Evaluate `agent` on `specs`, each `repetitions` times (module docstring); returns the
    summary (also written)."""
    if repetitions < 1:
        raise ValueError(f"--repetitions {repetitions}: must be at least 1")
    stream = stream or sys.stderr
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    jobs = [EvalJob(s, agent, agent_config, str(out), seed=seed + k,
                    repetition=k if repetitions > 1 else None, **job_kw)
            for s in specs for k in range(repetitions)]
    _check_plan(out, {"agent": agent, "agent_config": agent_config, "seed": seed,
                      "repetitions": repetitions, "routes_source": routes_source,
                      "routes": hashlib.sha256(routes_to_xml(specs).encode()).hexdigest(),
                      **{k: job_kw[k] for k in sorted(job_kw) if k not in ("video",
                                                                            "video_every")}})
    done: dict[str, RouteOutcome] = {}
    for j in jobs:  # finished by an earlier run of this evaluation: kept, not run again
        kept = _kept(out, j.route_id)
        if kept is not None and kept.results["termination"] != CRASHED:
            done[j.route_id] = kept
    failed: list[tuple[str, str]] = []
    order = [j.route_id for j in jobs]

    def write_summary(incomplete: bool) -> dict:
        outcomes = [done[i] for i in order if i in done]
        summary = eval_summary(outcomes, agent, routes_source, seed,
                               sorted(failed, key=lambda f: order.index(f[0])), repetitions)
        on_policy = [o.cot_on_policy for o in outcomes if o.cot_on_policy is not None]
        if on_policy:
            summary["cot_on_policy"] = merge(on_policy)
        if incomplete:
            summary["incomplete"] = {"done": len(done), "planned": len(jobs)}
        validate_eval_summary(summary)
        with atomic_write(out / SUMMARY_NAME) as tmp:
            tmp.write_text(json.dumps(summary, indent=1))
        with atomic_write(out / TABLE_NAME) as tmp:
            tmp.write_text(summary_markdown(summary))
        return summary

    reps = f" x {repetitions} repetitions" if repetitions > 1 else ""
    print(f"drivecot-eval: {agent} on {len(specs)} routes of {routes_source}{reps}, {workers} "
          f"worker(s), backend {backend} -> {out}"
          + (f"; {len(done)} done before" if done else ""), file=stream)
    write_summary(incomplete=True)
    todo = [j for j in jobs if j.route_id not in done]
    for job, outcome, err in run_all(run_eval_job, todo, workers, backend, address):
        rid = job.route_id
        if err is not None:
            failed.append((rid, err))
            print(f"drivecot-eval: route {rid} failed: {err.strip().splitlines()[-1]}",
                  file=stream)
            outcome = crashed_outcome(job)
        done[rid] = outcome
        s = outcome.results["scores"]
        print(f"drivecot-eval: {rid} DS {s['DS']:.1f} RC {s['RC']:.1f} IS {s['IS']:.3f} "
              f"{outcome.results['termination']} ({len(done)}/{len(jobs)})", file=stream)
        write_summary(incomplete=len(done) < len(jobs))
    return write_summary(incomplete=False)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="drivecot-eval", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", required=True,
                    help=f"{', '.join(sorted(DRIVERS))}, file:AGENT.py, ckpt:PATH or "
                         "module:Class")
    ap.add_argument("--agent-config", default="", help="passed to a leaderboard agent's setup")
    ap.add_argument("--routes", default="eval", help=f"{', '.join(SPLITS)} or a route file")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--route-ids", nargs="+", default=None, help="only these routes")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--backend", choices=BACKENDS, default="process")
    ap.add_argument("--address", default=None, help="Ray cluster address (--backend ray)")
    ap.add_argument("--seed", type=int, default=0, help="world seed of every route")
    ap.add_argument("--repetitions", type=int, default=1,
                    help="runs of each route, the k-th with world seed S + k (the "
                         "leaderboard's --repetitions)")
    ap.add_argument("--vehicles", type=int, default=ROUTE_VEHICLES, help="background vehicles")
    ap.add_argument("--pedestrians", type=int, default=ROUTE_PEDESTRIANS)
    ap.add_argument("--blocked-s", type=float, default=180.0,
                    help="end a route after the ego stood this long (s)")
    ap.add_argument("--max-s", type=float, default=None, help="cap on simulated s per route")
    ap.add_argument("--track", default=Track.SENSORS.value,
                    choices=[t.value for t in Track if "MAP" not in t.value],
                    help="the leaderboard track (its sensor limits; an agent's own track must "
                         "match it; the MAP tracks need an OpenDRIVE map: not yet)")
    ap.add_argument("--timeout", type=float, default=LEADERBOARD_TIMEOUT_S,
                    help="the leaderboard's --timeout: a driver whose set-up or step takes "
                         "longer (wall s) ends its route as an agent crash (0: no watchdog)")
    ap.add_argument("--video", action="store_true", help="write routes/<id>/run.mp4")
    ap.add_argument("--video-every", type=int, default=2, help="video: every N-th tick")
    ap.add_argument("--no-shadow", action="store_true",
                    help="no expert in shadow (it steps beside a driver with a CoT and gives "
                         "summary.json's cot_on_policy: each head's precision / recall)")
    a = ap.parse_args(argv)
    try:
        specs = load_routes(a.routes)
        if a.route_ids:
            unknown = sorted(set(a.route_ids) - {str(s.id) for s in specs})
            if unknown:
                raise DriverSpecError(f"--route-ids {unknown} not in {a.routes}")
            specs = [s for s in specs if str(s.id) in set(a.route_ids)]
        agent = a.agent
        if agent.startswith("file:"):  # workers may start elsewhere: an absolute path
            agent = "file:" + str(Path(agent[5:]).resolve())
        if a.repetitions < 1:
            raise DriverSpecError(f"--repetitions {a.repetitions}: must be at least 1")
        driver = make_eval_driver(agent, a.agent_config, Track(a.track))  # fail here, once
        if isinstance(driver, AgentDriver):
            driver.check()
    except ValueError as e:  # DriverSpecError, AgentLoadError, SensorSpecError, RouteFileError
        print(f"drivecot-eval: {e}", file=sys.stderr)
        return 2
    summary = evaluate(specs, agent, a.out, a.routes, a.workers, a.backend, a.address,
                       a.agent_config, seed=a.seed, repetitions=a.repetitions,
                       vehicles=a.vehicles,
                       pedestrians=a.pedestrians, blocked_s=a.blocked_s, max_s=a.max_s,
                       video=a.video, video_every=a.video_every, shadow=not a.no_shadow,
                       timeout_s=a.timeout, track=a.track)
    g = summary["global"]
    print(json.dumps({"out": str(a.out), "summary": str(a.out / SUMMARY_NAME),
                      "n_routes": g["n_routes"], "DS": g["DS"], "RC": g["RC"], "IS": g["IS"],
                      "failed": [f["route_id"] for f in summary["failed"]]}))
    crashed = summary["global"]["terminations"].get(AGENT_CRASHED, 0)
    return 1 if summary["failed"] or crashed else 0


if __name__ == "__main__":
    sys.exit(main())
