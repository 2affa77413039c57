"""Generation end to end on a tiny dataset: layout, round trip of every field, determinism,
resume after a kill in the middle of a scenario, failing scenarios, plans that differ."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dataset.generate import generate
from dataset.jobs import plan_jobs, run_job
from dataset.record import RECORDED, TRIGGER_TIMEOUT
from dataset.schema import SCHEMA_VERSION, row_schema
from dataset.shards import PART_SUFFIX
from scenarios.route_file import ParamValue, read_routes
from tests.dataset.gen_helpers import LIMIT, TINY, tiny_dataset

ROOT = Path(__file__).resolve().parents[2]


def _shard_rows(out: Path) -> pa.Table:
    manifest = json.loads((out / "meta/manifest.json").read_text())
    return pa.concat_tables(pq.read_table(out / s["path"]) for s in manifest["shards"])


def test_layout_and_summary(tiny):
    out, summary = tiny
    assert summary["status"] == "complete" and summary["failed"] == []
    assert summary["scenarios"] == LIMIT
    assert sum(summary["terminations"].values()) == LIMIT
    info = json.loads((out / "meta/info.json").read_text())
    manifest = json.loads((out / "meta/manifest.json").read_text())
    assert info["schema_version"] == manifest["schema_version"] == SCHEMA_VERSION
    assert info["fps"] == 2 and info["sim_fps"] == 20
    assert set(info["cameras"]) == set(TINY.cameras)
    k = np.array(info["cameras"]["CAM_FRONT"]["K"])
    assert k.shape == (3, 3) and k[0, 2] == 32.0 and k[1, 2] == 16.0
    assert not (out / "parts").exists()
    rows = sum(s["rows"] for s in manifest["shards"])
    assert rows == manifest["total_rows"] == info["total_rows"] == summary["samples"] > 0
    for s in manifest["shards"]:
        p = out / s["path"]
        assert p.parent.name == s["split"] and pq.ParquetFile(p).metadata.num_rows == s["rows"]
    scen = pq.read_table(out / "meta/scenarios.parquet").to_pylist()
    assert [r["scenario_id"] for r in scen] == sorted(
        (r["scenario_id"] for r in scen), key=lambda s: [r["scenario_id"] for r in scen].index(s))
    assert {r["split"] for r in scen} <= {"train", "val", "test"}
    assert sum(r["frames"] for r in scen) == rows
    table = _shard_rows(out)
    assert table.schema.equals(row_schema(TINY.cameras, TINY.lidar))
    assert table.column("index").to_pylist() == list(range(rows))


def test_every_field_round_trips(tiny, routes_xml):
    """A job run again gives exactly the rows its shard holds (all columns but the global
    index, which the packer assigns)."""
    out, _ = tiny
    job = plan_jobs(read_routes(routes_xml), routes_xml.stem)[1]
    res = run_job(job, TINY)
    table = _shard_rows(out)
    mask = pa.compute.equal(table.column("scenario_id"), job.scenario_id)
    stored = table.filter(mask).drop_columns(["index"])
    assert res.table.num_rows == stored.num_rows > 0
    assert res.table.drop_columns(["index"]).equals(stored)
    if res.meta["termination"] == RECORDED:
        assert res.table.num_rows == int(TINY.record_s * 2)
    ts = res.table.column("timestamp").to_numpy()
    assert np.allclose(ts, 0.5 * np.arange(len(ts)), atol=1e-4)
    lidar = res.table.column("lidar")[0].values.flatten().to_numpy().reshape(-1, 4)
    assert len(lidar) > 100 and np.all(np.linalg.norm(lidar[:, :3], axis=1) <= 85.0 + 1e-3)
    assert all(len(s) > 0 for s in res.table.column("text_decision").to_pylist())


def test_same_seed_same_checksums_other_seed_differs(tiny, routes_xml, tmp_path):
    out, _ = tiny
    again = tmp_path / "again"
    tiny_dataset(again, routes_xml)
    sums = [s["sha256"] for s in json.loads((out / "meta/manifest.json").read_text())["shards"]]
    assert sums == [s["sha256"] for s in
                    json.loads((again / "meta/manifest.json").read_text())["shards"]]
    other = tmp_path / "other"
    tiny_dataset(other, routes_xml, replace(TINY, seed=1))
    assert sums != [s["sha256"] for s in
                    json.loads((other / "meta/manifest.json").read_text())["shards"]]


def test_two_workers_give_the_same_dataset(tiny, routes_xml, tmp_path):
    out, _ = tiny
    pooled = tmp_path / "pooled"
    generate(read_routes(routes_xml), routes_xml.stem, pooled, TINY, workers=2, limit=LIMIT,
             stream=io.StringIO())
    assert json.loads((out / "meta/manifest.json").read_text()) == json.loads(
        (pooled / "meta/manifest.json").read_text())


def test_resume_after_kill_mid_scenario_equals_uninterrupted(tiny, routes_xml, tmp_path):
    out, _ = tiny
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps(TINY.to_dict()))
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "dataset.generate", "--routes", str(routes_xml), "--out",
           str(killed), "--config", str(cfg), "--workers", "1", "--limit", str(LIMIT)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts = killed / "parts"
    deadline = time.time() + 600  # generous: a loaded 2-core machine needs minutes
    while time.time() < deadline and not (parts.is_dir() and any(parts.glob(f"*{PART_SUFFIX}"))):
        assert proc.poll() is None, "the generation ended before its first part was seen"
        time.sleep(0.01)
    # the next scenario starts as the part is written: the kill lands in it (a tiny scenario
    # takes about 0.25 s on a quiet machine, so any further wait could outlast the run)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = list(parts.glob(f"*{PART_SUFFIX}"))
    assert 1 <= len(done) < LIMIT, "the kill must land after one scenario and before the end"
    assert not (killed / "meta/manifest.json").exists()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"({len(done)} done before)" in r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["status"] == "complete"
    a = json.loads((out / "meta/manifest.json").read_text())
    b = json.loads((killed / "meta/manifest.json").read_text())
    assert a == b


def test_failing_scenario_is_reported_retried_and_the_rest_go_on(routes_xml, tmp_path):
    routes = read_routes(routes_xml)
    r0 = routes[0]
    x, y, z, yaw = r0.scenarios[0].trigger_point
    bad = replace(r0.scenarios[0], trigger_point=(x, y, z, yaw + 180.0))  # facing the wrong way
    routes = [replace(r0, scenarios=[bad, *r0.scenarios[1:]])]
    log = io.StringIO()
    summary = generate(routes, "tiny", tmp_path / "ds", TINY, workers=1, limit=2, stream=log)
    assert [f["scenario_id"] for f in summary["failed"]] == [f"{r0.id}.00.{bad.type}"]
    assert "off the route" in summary["failed"][0]["error"]
    assert log.getvalue().count("failed (attempt") == 2  # tried, then retried once
    assert summary["scenarios"] == 1 and summary["samples"] > 0
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["failures"][0]["seed"] == summary["failed"][0]["seed"]


def test_a_scenario_that_cannot_be_placed_is_recorded_with_its_reason(routes_xml, tmp_path):
    r0 = read_routes(routes_xml)[0]
    s0 = r0.scenarios[0]
    nowhere = replace(s0, type="ParkingExit", name="ParkingExit_1",  # no parking on the left
                      params={"direction": ParamValue("left")})
    summary = generate([replace(r0, scenarios=[nowhere])], "tiny", tmp_path / "ds", TINY,
                       workers=1, stream=io.StringIO())
    assert summary["terminations"] == {"left_out": 1} and summary["failed"] == []
    [row] = pq.read_table(tmp_path / "ds/meta/scenarios.parquet").to_pylist()
    assert row["termination"] == "left_out" and row["left_out_reason"]
    info = json.loads((tmp_path / "ds/meta/info.json").read_text())
    assert info["scenarios_left_out"] == [{"scenario_id": row["scenario_id"],
                                           "route_id": str(r0.id), "type": "ParkingExit",
                                           "reason": row["left_out_reason"]}]


def test_a_rerun_retries_failed_scenarios_with_the_route_file_fixed(routes_xml, tmp_path):
    r0 = read_routes(routes_xml)[0]
    x, y, z, yaw = r0.scenarios[0].trigger_point
    bad = replace(r0.scenarios[0], trigger_point=(x, y, z, yaw + 180.0))
    out = tmp_path / "ds"
    first = generate([replace(r0, scenarios=[bad, *r0.scenarios[1:]])], "tiny", out, TINY,
                     workers=1, limit=2, stream=io.StringIO())
    assert len(first["failed"]) == 1 and first["scenarios"] == 1
    log = io.StringIO()
    again = generate([r0], "tiny", out, TINY, workers=1, limit=2, stream=log)  # file fixed
    assert "retrying the 1 failed scenario(s)" in log.getvalue()
    assert again["status"] == "complete" and again["failed"] == [] and again["scenarios"] == 2
    assert not (out / "parts").exists()
    generate([r0], "tiny", tmp_path / "fresh", TINY, workers=1, limit=2, stream=io.StringIO())

    def shards(root):
        return [sh["sha256"] for sh in json.loads((root / "meta/manifest.json").read_text())[
            "shards"]]

    assert shards(out) == shards(tmp_path / "fresh")  # as if it had never failed
    assert generate([r0], "tiny", out, TINY, workers=1, limit=2,
                    stream=io.StringIO())["status"] == "complete already"
    s1 = r0.scenarios[1]  # a recorded scenario changed: its rows are stale
    changed = replace(r0, scenarios=[r0.scenarios[0], replace(
        s1, trigger_point=(*s1.trigger_point[:2], 1.0, s1.trigger_point[3])), *r0.scenarios[2:]])
    with pytest.raises(SystemExit, match=r"changed in the route file since they were recorded"):
        generate([changed], "tiny", out, TINY, workers=1, limit=2, stream=io.StringIO())
    over = generate([changed], "tiny", out, TINY, workers=1, limit=2, stream=io.StringIO(),
                    overwrite=True)
    assert over["status"] == "complete" and over["new_samples"] == over["samples"]


def test_one_writer_per_folder_and_a_dead_writer_leaves_no_lock(routes_xml, tmp_path):
    out = tmp_path / "ds"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from pathlib import Path; from dataset.lock import writer_lock\n"
        "with writer_lock(Path(sys.argv[1])):\n    print('held', flush=True); time.sleep(60)"),
        str(out)], stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parents[2])
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(SystemExit, match=f"being written by another run \\(pid {holder.pid}"):
        tiny_dataset(out, routes_xml)
    assert not (out / "meta").exists()  # refused before anything was written
    holder.kill()  # as the OOM killer would: no clean-up runs
    holder.wait()
    assert tiny_dataset(out, routes_xml)["status"] == "complete"


def test_resume_with_another_config_is_refused(tiny, routes_xml):
    out, _ = tiny
    with pytest.raises(SystemExit, match="jpeg_quality: 90 -> 50"):
        tiny_dataset(out, routes_xml, replace(TINY, jpeg_quality=50))


def test_complete_dataset_is_not_regenerated(tiny, routes_xml):
    out, _ = tiny
    before = (out / "meta/manifest.json").stat().st_mtime_ns
    again = tiny_dataset(out, routes_xml)
    assert again["status"] == "complete already"
    assert (out / "meta/manifest.json").stat().st_mtime_ns == before


def test_generated_dataset_validates(tiny, capsys):
    from dataset.validate import main as validate

    out, _ = tiny
    assert validate([str(out)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["ok"] is True


def test_lead_in_recording_gives_a_standing_start_before_the_trigger(routes_xml):
    """record_lead_in with start_speed_share 0: the job's rows begin at the run's start with the
    ego at rest, before the trigger (negative timestamps), then go on into a trigger window as
    long as without the lead-in, on one 2 Hz cadence (clips stay evenly spaced)."""
    job = plan_jobs(read_routes(routes_xml), routes_xml.stem)[1]
    cfg = replace(TINY, start_speed_share=0.0)
    plain = run_job(job, cfg).table
    lead = run_job(job, replace(cfg, record_lead_in=True)).table
    ts = np.asarray(lead.column("timestamp").to_numpy())
    n_lead = int((ts < 0).sum())
    assert n_lead >= 2 and lead.num_rows - n_lead == plain.num_rows > 0
    assert float(lead.column("sim_time")[0].as_py()) < 0.5
    assert float(lead.column("ego_speed_kmh")[0].as_py()) < 1.0
    np.testing.assert_allclose(np.diff(ts), 0.5, atol=1e-4)
    assert 0.0 <= ts[n_lead] < 0.5 and ts[-1] < cfg.record_s
    assert lead.column("frame_index").to_pylist() == list(range(lead.num_rows))


def test_lead_in_of_a_scenario_never_triggered_is_not_kept(routes_xml):
    """A trigger timeout records nothing, the lead-in's samples included."""
    job = plan_jobs(read_routes(routes_xml), routes_xml.stem)[1]
    res = run_job(job, replace(TINY, record_lead_in=True, start_speed_share=0.0,
                               trigger_timeout_s=1.0))
    assert res.meta["termination"] == TRIGGER_TIMEOUT and res.table.num_rows == 0


def test_on_policy_jobs_are_driven_by_the_driver_and_labelled_by_the_expert(routes_xml):
    """DAgger: IDM drives (it ignores lights and signs), the expert in shadow labels every
    sample, and takes over in about a beta share of the 2-4 s segments."""
    job = plan_jobs(read_routes(routes_xml), "tiny")[0]
    base = replace(TINY, record_s=6.0, start_speed_share=0.0, record_lead_in=True)
    expert = run_job(job, base).table
    assert set(expert.column("driver").to_pylist()) == {"expert"}
    assert all(expert.column("expert_drove").to_pylist())
    cfg = replace(base, driver="idm", beta=0.0, dagger_round=2)
    idm = run_job(job, cfg).table
    assert idm.num_rows > 4
    assert set(idm.column("driver").to_pylist()) == {"idm"}
    assert set(idm.column("dagger_round").to_pylist()) == {2}
    assert not any(idm.column("expert_drove").to_pylist())
    # the labels are the expert's CoT (waypoints, decisions), not IDM's (which has none)
    assert idm.column("text_decision").null_count == 0
    assert np.isfinite(np.asarray(idm.column("waypoints").combine_chunks().flatten()
                                  .flatten())).all()
    # a different drive: IDM's controls differ from the expert's on the same job
    n = min(idm.num_rows, expert.num_rows)
    assert not np.allclose(idm.column("throttle").to_numpy()[:n],
                           expert.column("throttle").to_numpy()[:n])
    again = run_job(job, cfg).table
    assert again.equals(idm)  # deterministic
    full = run_job(job, replace(cfg, beta=1.0)).table
    assert all(full.column("expert_drove").to_pylist())
    assert np.array_equal(full.column("throttle").to_numpy(), expert.column("throttle").to_numpy())
