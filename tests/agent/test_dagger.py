"""drivecot-dagger end to end on a tiny set-up: a round generates on-policy data driven by the
run it starts from and labelled by the expert, fine-tunes on both datasets, evaluates, writes
its row, and a second call finds the round done."""

from __future__ import annotations

import io
import json

import numpy as np
import pyarrow.parquet as pq

from agent.dagger import main as dagger
from agent.train import main as train
from dataset.generate import generate
from scenarios.route_file import RouteSpec, read_routes, write_routes
from tests.agent.helpers import tiny_config
from tests.dataset.gen_helpers import TINY, write_route_file
from tests.scenarios.criteria_helpers import short_route


def test_one_round(tmp_path, capsys):
    routes = write_route_file(tmp_path / "train.xml")
    base = tmp_path / "base"
    generate(read_routes(routes), "tiny", base, TINY, workers=1, limit=3, stream=io.StringIO())
    conf = tmp_path / "tiny.json"
    conf.write_text(json.dumps(tiny_config(n_views=2).to_dict()))
    run = tmp_path / "run"
    train(["--data", str(base), "--config", str(conf), "--out", str(run), "--epochs", "1",
           "--workers", "0", "--batch-size", "4"])
    assert (run / "calibration.json").exists()
    route = short_route("urban", 1, 60.0)
    evals = tmp_path / "eval.xml"
    write_routes(evals, [RouteSpec(id="e0", town="urban:0", weathers=(), scenarios=[],
                                   waypoints=np.c_[route.points[[0, -1]], np.zeros(2)])])
    gen = tmp_path / "gen.json"
    gen.write_text(json.dumps(TINY.to_dict() | {"start_speed_random": True}))
    args = ["--init", str(run), "--data", str(base), "--routes", str(routes), "--out",
            str(tmp_path / "dagger"), "--rounds", "1", "--beta", "0.5", "--gen-config",
            str(gen), "--limit", "2", "--epochs", "1", "--batch-size", "4",
            "--eval-routes", str(evals), "--workers", "1"]
    assert dagger(args) == 0
    out = tmp_path / "dagger"
    rows = [json.loads(x) for x in (out / "rounds.jsonl").read_text().splitlines()]
    assert [r["round"] for r in rows] == [0, 1] and rows[1]["beta"] == 0.5
    assert rows[1]["new_samples"] > 0 and "DS" in rows[1]
    data = pq.read_table(out / "round1/data/data").to_pydict()
    assert set(data["driver"]) == {f"ckpt:{(run / 'best.pt').resolve()}"}
    assert set(data["dagger_round"]) == {1}
    info = json.loads((out / "round1/run/dataset.json").read_text())
    assert info["data"] == [str(base), str(out / "round1/data")]  # both datasets trained on
    assert "| 1 | 0.5 |" in (out / "rounds.md").read_text()
    assert dagger(args) == 0  # done: nothing runs again
    assert len((out / "rounds.jsonl").read_text().splitlines()) == 2
