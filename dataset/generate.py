"""`drivecot-generate`: run the expert on every scenario of a route set and write a
CoT-labelled dataset folder (layout in ../shared/DESIGN.md and dataset.shards).

    drivecot-generate                                   # the small built-in default
    drivecot-generate --routes train --out DIR --workers 2
    drivecot-generate --routes my_routes.xml --out DIR --resolution 704x384 --no-lidar

Each scenario is a job (dataset.jobs) run on a backend (dataset.backends; the process pool
keeps the jobs of one town on the workers that ran that town before); a finished job is a
part file, so a killed run started again with the same arguments skips what is done and gives
the same dataset as an uninterrupted run. A job that raises is reported with its seed and
retried once after the others; what still fails is left out and listed in the summary (and in
meta/info.json), and its part files stay: a rerun retries the failed scenarios (with the route
file as it is then) and packs the shards again. When all jobs are done: splits by scenario
(dataset.splits), shards, the manifest, meta/info.json and meta/scenarios.parquet. The last
line printed is a JSON summary.

One run writes a folder at a time (dataset.lock: a second is refused, naming the first's pid).
The plan (meta/plan.json: config, route set, scenarios, a digest of each scenario's route
spec) must match to resume; a scenario changed in the route file after it was recorded is
refused, and --overwrite starts the folder anew.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
from collections import Counter
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import TextIO

import pyarrow as pa
import pyarrow.parquet as pq

from dataset.backends import BACKENDS, run_all
from dataset.config import GenerateConfig, parse_resolution
from dataset.jobs import ScenarioJob, job_seed, plan_jobs, run_job
from dataset.lock import FolderBusy, writer_lock
from dataset.progress import Progress
from dataset.record import LEFT_OUT
from dataset.schema import SAMPLE_HZ, SCHEMA_VERSION, features, row_schema
from dataset.shards import (
    INFO,
    MANIFEST,
    SCENARIOS,
    SPLIT_ORDER,
    atomic_write,
    done_parts,
    pack,
    remove_parts,
    write_json,
    write_part,
)
from dataset.splits import assign_splits, split_report
from scenarios.route_file import RouteSpec, read_routes, routes_to_xml
from scenarios.route_sets import builtin_routes
from sim.config import DT

PLAN = "meta/plan.json"
DEFAULT_OUT = Path("drivecot_dataset")
DEFAULT_LIMIT = 16  # scenarios of the built-in default (about a minute on two cores)
ROUTE_SETS = ("train", "val", "test")


def load_routes(source: str) -> tuple[list[RouteSpec], str]:
    """(route specs, route set name) of a built-in set name or a route file path."""
    if source in ROUTE_SETS:
        return builtin_routes(source), source
    path = Path(source)
    if not path.is_file():
        raise SystemExit(f"drivecot-generate: --routes {source!r} is neither a built-in set "
                         f"({', '.join(ROUTE_SETS)}) nor a route file")
    return read_routes(path), path.stem


def _work(job: ScenarioJob, cfg: GenerateConfig, root: Path) -> dict:
    """Run one job in a worker and write its part; returns the part's info."""
    res = run_job(job, cfg)
    info = {"meta": res.meta, "counts": res.counts, "sim_s": res.sim_s, "wall_s": res.wall_s,
            "peak_rss_bytes": res.peak_rss_bytes}
    write_part(root, job.scenario_id, res.table, info)
    return info


def _town(job: ScenarioJob) -> str:
    """A job's town: the pool keeps a town's jobs on the workers that built its map."""
    return job.route.town


def _digests(jobs: list[ScenarioJob]) -> dict[str, str]:
    """scenario id -> SHA-256 (16 hex) of what its data comes from: its route's XML with
    that scenario alone (waypoints, town, weather and the scenario's own parameters)."""
    return {j.scenario_id: hashlib.sha256(routes_to_xml(
        [replace(j.route, scenarios=[j.scenario])]).encode()).hexdigest()[:16] for j in jobs}


def _check_plan(out: Path, plan: dict, recorded: set[str]) -> None:
    """Record the plan of a run; refuse to resume a run planned differently (config, route
    set, scenario list), or one where a scenario whose rows the folder holds (`recorded`)
    changed in the route file since. A changed scenario with no rows yet (a failed one,
    fixed) is taken as it is now."""
    path = out / PLAN
    plan = json.loads(json.dumps(plan))  # tuples as the file holds them: lists
    if path.exists():
        old = json.loads(path.read_text())
        for key in ("config", "route_set", "scenarios"):
            if old.get(key) != plan.get(key):
                diff = key
                if key == "config":
                    diff = ", ".join(f"config.{k}: {old[key].get(k)!r} -> {v!r}"
                                     for k, v in plan[key].items() if old[key].get(k) != v)
                raise SystemExit(f"drivecot-generate: {out} holds a run planned differently "
                                 f"({diff}); use another --out, or --overwrite to start it "
                                 f"anew")
        before = old.get("digests", plan["digests"])  # (older versions' plans have none)
        stale = sorted(sid for sid, d in plan["digests"].items()
                       if before.get(sid) != d and sid in recorded)
        if stale:
            raise SystemExit(f"drivecot-generate: {out}: scenario(s) {stale} changed in the "
                             f"route file since they were recorded; use another --out, or "
                             f"--overwrite to start it anew")
        if old == plan:
            return
    write_json(path, plan)


def _recorded(out: Path) -> set[str]:
    """Ids of the scenarios whose rows the folder holds (packed shards and parts)."""
    ids = set(done_parts(out))
    if (out / MANIFEST).exists():
        manifest = json.loads((out / MANIFEST).read_text())
        ids |= {sid for sh in manifest["shards"] for sid in sh["scenarios"]}
    return ids


def _clear(out: Path) -> None:
    """--overwrite: remove what drivecot-generate wrote in `out` (its parts, shards, meta and
    the agent's feature cache of them); other files stay."""
    for name in ("parts", "data", "meta", "cache"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)


def _calibration(cfg: GenerateConfig) -> dict:
    return {c.id: {"x": c.x, "y": c.y, "z": c.z, "roll": c.roll, "pitch": c.pitch,
                   "yaw": c.yaw, "fov": c.fov, "width": c.width, "height": c.height,
                   "K": c.intrinsics().tolist(), "cam_to_ego": c.cam_to_ego().tolist()}
            for c in cfg.camera_specs()}


def _finish(out: Path, jobs: list[ScenarioJob], cfg: GenerateConfig, failures: list[dict]
            ) -> dict:
    """Splits, shards, scenarios table, info.json and the manifest from the parts."""
    parts = done_parts(out)
    ids = [j.scenario_id for j in jobs if j.scenario_id in parts]
    sizes = {i: parts[i]["meta"]["frames"] for i in ids}
    counts = {i: {f: {int(c): n for c, n in d.items()} for f, d in parts[i]["counts"].items()}
              for i in ids}
    splits = assign_splits(counts, sizes, cfg.seed)
    by_split = {s: [i for i in ids if splits[i] == s] for s in SPLIT_ORDER}
    schema = row_schema(cfg.cameras, cfg.lidar)
    manifest = pack(out, by_split, schema, cfg.shard_mb)
    rows = [{"left_out_reason": "", **parts[i]["meta"], "split": splits[i]} for i in ids]
    table = pa.Table.from_pylist(rows, schema=pa.schema([
        ("scenario_id", pa.string()), ("episode_index", pa.int32()), ("type", pa.string()),
        ("name", pa.string()), ("route_id", pa.string()), ("route_set", pa.string()),
        ("town", pa.string()), ("map", pa.string()), ("map_seed", pa.int32()),
        ("weather", pa.string()), ("time_of_day", pa.string()), ("seed", pa.int64()),
        ("frames", pa.int32()), ("split", pa.string()), ("termination", pa.string()),
        ("left_out_reason", pa.string())]))
    with atomic_write(out / SCENARIOS) as tmp:
        pq.write_table(table, tmp)
    report = split_report(counts, sizes, splits)
    info = {"schema_version": SCHEMA_VERSION, "fps": SAMPLE_HZ, "sim_fps": round(1 / DT),
            "jpeg_quality": cfg.jpeg_quality, "image_compression": "jpeg (lossy)",
            "cameras": _calibration(cfg),
            "lidar": cfg.lidar_spec().__dict__ if cfg.lidar else None,
            "features": features(schema), "splits": by_split,
            "total_rows": manifest["total_rows"], "total_scenarios": len(ids),
            "split_report": report, "failures": failures,
            "scenarios_left_out": [{k: r[k] for k in ("scenario_id", "route_id", "type")}
                                   | {"reason": r["left_out_reason"]}
                                   for r in rows if r["termination"] == LEFT_OUT],
            "generator": {"config": cfg.to_dict(), "route_set": jobs[0].route_set if jobs
                          else ""}}
    write_json(out / INFO, info)
    write_json(out / MANIFEST, manifest)
    if not failures:  # with failures the parts stay, so that a rerun retries and repacks
        remove_parts(out)
    ends = Counter(parts[i]["meta"]["termination"] for i in ids)
    return {"samples": manifest["total_rows"], "scenarios": len(ids),
            "terminations": dict(sorted(ends.items())),
            "shards": len(manifest["shards"]),
            "split_samples": {s: report["splits"].get(s, {}).get("samples", 0)
                              for s in SPLIT_ORDER},
            "largest_difference": report["largest_difference"],
            "classes_missing_from_splits": len(report["missing"])}


def generate(routes: list[RouteSpec], route_set: str, out: Path, cfg: GenerateConfig,
             workers: int = 2, backend: str = "process", address: str | None = None,
             limit: int | None = None, stream: TextIO | None = None,
             overwrite: bool = False) -> dict:
    """Generate (or resume) the dataset of these routes in `out`; returns the summary. One
    run per folder at a time (dataset.lock); `overwrite` first removes what an earlier run
    wrote there. A finished dataset with failed scenarios is resumed too: they are retried
    and the shards packed again."""
    stream = stream or sys.stderr
    out = Path(out)
    if workers < 1:  # before anything is written
        raise ValueError(f"--workers {workers}: must be at least 1")
    if limit is not None and limit < 1:
        raise ValueError(f"--limit {limit}: must be at least 1 (the first N scenarios)")
    try:
        with writer_lock(out):
            if overwrite:
                _clear(out)
            return _generate(routes, route_set, out, cfg, workers, backend, address, limit,
                             stream)
    except FolderBusy as e:
        raise SystemExit(f"drivecot-generate: {e}") from None


def _generate(routes: list[RouteSpec], route_set: str, out: Path, cfg: GenerateConfig,
              workers: int, backend: str, address: str | None, limit: int | None,
              stream: TextIO) -> dict:
    jobs = plan_jobs(routes, route_set)[:limit]
    _check_plan(out, {"schema_version": SCHEMA_VERSION, "config": cfg.to_dict(),
                      "route_set": route_set, "scenarios": [j.scenario_id for j in jobs],
                      "digests": _digests(jobs)}, _recorded(out))
    t0 = time.perf_counter()
    if (out / MANIFEST).exists():
        failures = json.loads((out / INFO).read_text()).get("failures", [])
        if not failures:
            remove_parts(out)  # a run killed after its manifest was written
            manifest = json.loads((out / MANIFEST).read_text())
            return {"out": str(out), "status": "complete already",
                    "samples": manifest["total_rows"], "shards": len(manifest["shards"])}
        if not (out / "parts").is_dir():
            raise SystemExit(f"drivecot-generate: {out} has {len(failures)} failed scenario(s) "
                             f"but not the parts to pack them with (written by an older "
                             f"version); use --overwrite to generate it anew")
        print(f"drivecot-generate: retrying the {len(failures)} failed scenario(s) of {out}",
              file=stream)
        (out / MANIFEST).unlink()  # unfinished until the retry has packed the shards again
        shutil.rmtree(out / "data", ignore_errors=True)
    done = done_parts(out)
    todo = [j for j in jobs if j.scenario_id not in done]
    print(f"drivecot-generate: {len(jobs)} scenarios ({len(jobs) - len(todo)} done before), "
          f"{workers} worker(s), backend {backend} -> {out}", file=stream)
    progress = Progress(len(jobs), len(jobs) - len(todo), stream=stream)
    failed: dict[str, dict] = {}
    sim_s = wall_s = 0.0
    peak = 0
    work = partial(_work, cfg=cfg, root=out)
    queue = todo
    for attempt in (1, 2):
        again = []
        for job, info, err in run_all(work, queue, workers, backend, address, group=_town):
            if err is not None:
                seed = job_seed(cfg, job.scenario_id)
                last = err.strip().splitlines()[-1]
                print(f"\ndrivecot-generate: scenario {job.scenario_id} (seed {seed}) failed "
                      f"(attempt {attempt}): {last}", file=stream)
                failed[job.scenario_id] = {"scenario_id": job.scenario_id, "seed": seed,
                                           "error": last}
                again.append(job)
                continue
            failed.pop(job.scenario_id, None)
            sim_s += info["sim_s"]
            wall_s += info["wall_s"]
            peak = max(peak, info["peak_rss_bytes"])
            progress.update(info["meta"]["frames"])
        queue = again
        if not queue:
            break
    progress.close()
    summary = _finish(out, jobs, cfg, list(failed.values()))
    dt = time.perf_counter() - t0
    return {"out": str(out), "status": "complete", **summary, "failed": list(failed.values()),
            "new_samples": progress.samples, "wall_s": round(dt, 2),
            "samples_per_s": round(progress.samples / dt, 2) if dt > 0 else None,
            "sim_s_total": round(sim_s, 2),
            "peak_rss_gib_per_worker": round(peak / 2**30, 3)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="drivecot-generate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--routes", default=None,
                    help="a route file or a built-in set (train / val / test); default: the "
                         f"first {DEFAULT_LIMIT} scenarios of the built-in train set")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backend", choices=BACKENDS, default="process")
    ap.add_argument("--address", default=None, help="Ray cluster address (--backend ray)")
    ap.add_argument("--resolution", default=None, help="camera WIDTHxHEIGHT px (704x384)")
    ap.add_argument("--cameras", nargs="+", default=None, help="camera ids (default: all six)")
    ap.add_argument("--no-lidar", action="store_true")
    ap.add_argument("--jpeg-quality", type=int, default=None, help="1..100 (90)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N scenarios")
    ap.add_argument("--seed", type=int, default=None, help="base seed of the jobs (0)")
    ap.add_argument("--shard-mb", type=float, default=None)
    ap.add_argument("--driver", default=None,
                    help="who drives, as drivecot-eval --agent (default: expert); any other "
                         "driver drives with the expert in shadow labelling every sample")
    ap.add_argument("--agent-config", default=None, help="the driver's config file")
    ap.add_argument("--beta", type=float, default=None,
                    help="with --driver: the chance per 2-4 s segment that the expert drives")
    ap.add_argument("--round", type=int, default=None, help="DAgger round number (recorded)")
    ap.add_argument("--config", type=Path, default=None,
                    help="JSON file of GenerateConfig fields; the flags above override it")
    ap.add_argument("--overwrite", action="store_true",
                    help="first remove what an earlier run wrote in --out (parts, shards, "
                         "meta), e.g. after a change of config or routes")
    a = ap.parse_args(argv)
    try:
        base = GenerateConfig.from_file(a.config) if a.config else GenerateConfig()
        kw: dict = {"resolution": parse_resolution(a.resolution) if a.resolution else None,
                    "lidar": False if a.no_lidar else None, "jpeg_quality": a.jpeg_quality,
                    "seed": a.seed, "shard_mb": a.shard_mb,
                    "cameras": tuple(a.cameras) if a.cameras else None,
                    "driver": a.driver, "driver_config": a.agent_config, "beta": a.beta,
                    "dagger_round": a.round}
        cfg = replace(base, **{k: v for k, v in kw.items() if v is not None})
    except ValueError as e:
        ap.error(str(e))
    routes, route_set = load_routes(a.routes or "train")
    limit = a.limit if a.limit is not None else (DEFAULT_LIMIT if a.routes is None else None)
    try:
        summary = generate(routes, route_set, a.out, cfg, a.workers, a.backend, a.address,
                           limit, overwrite=a.overwrite)
    except ValueError as e:
        ap.error(str(e))
    print(json.dumps(summary))
    return 0 if not summary.get("failed") else 1


if __name__ == "__main__":
    sys.exit(main())
