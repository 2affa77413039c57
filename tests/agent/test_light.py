"""The light view: its crops of a dataset split (cached, found again), its training (resumed,
deterministic, loadable) and its place in the driver's CoT."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from agent.decision import margin
from agent.driver import CheckpointDriver, DriverConfig
from agent.light import (
    LIGHT_FILE,
    LIGHT_INFO,
    LightConfig,
    LightNet,
    crop_cache,
    hazard_margin,
    load_light,
    save_light,
    train_light,
    with_light_view,
)
from dataset.reader import ClipDataset, decode_jpeg
from expert.cot import FinalDecision
from sim.types import LightState
from tests.agent.test_driver import _drive, _run
from tests.dataset.helpers import write_dataset

CFG = LightConfig(top_rows=12, widths=(4, 8), grid=(1, 2))


def test_outputs_and_bad_config():
    net = LightNet(CFG)
    o = net(torch.zeros(5, 3, 12, 32, dtype=torch.uint8))
    assert o["light_state"].shape == (5, len(LightState)) and o["light_hazard"].shape == (5, 2)
    with pytest.raises(ValueError, match="top_rows 4"):
        LightConfig(top_rows=4)


def test_a_hazard_needs_a_red_or_yellow_lamp():
    state = torch.tensor([[0.0, 5.0, 0.0, 0.0], [0.0, 0.0, 0.0, 5.0], [0.0, 0.0, 5.0, 0.0],
                          [5.0, 0.0, 0.0, 0.0]])  # green, red, yellow, none
    hazard = torch.tensor([[0.0, 3.0]] * 4)
    m = hazard_margin({"light_state": state, "light_hazard": hazard})
    assert m.tolist() == [-math.inf, 3.0, 3.0, -math.inf]
    out, thr = with_light_view({"x": torch.zeros(4)}, {"junction": 0.5},
                               {"light_state": state, "light_hazard": hazard}, 1.0)
    assert thr == {"junction": 0.5, "light_hazard": 1.0} and "x" in out
    assert (margin(out["light_hazard"], 1) > 1.0).tolist() == [False, True, True, False]


def test_crops_are_the_top_rows_and_are_found_again(tmp_path):
    root = write_dataset(tmp_path / "ds", frames=3)
    crops, labels = crop_cache(root, "train", CFG, log=lambda s: None)
    clips = ClipDataset(root, "train", frames=1, cameras=("CAM_FRONT",))
    assert crops.shape == (len(clips), 3, 12, 32) and len(labels["light_state"]) == len(clips)
    shard, group, row = clips.where[4]
    jpeg = clips._group(int(shard), int(group)).column("CAM_FRONT")[int(row)].as_py()
    assert np.array_equal(crops[4], decode_jpeg(jpeg)[:, :12])
    path = next((root / "cache").glob("light-*.npy"))
    mtime = path.stat().st_mtime_ns
    crop_cache(root, "train", CFG, log=lambda s: None)
    assert path.stat().st_mtime_ns == mtime
    crop_cache(root, "train", LightConfig(top_rows=16, widths=(4,)), log=lambda s: None)
    assert len(list((root / "cache").glob("light-*.npy"))) == 2  # another crop, another file


def test_training_is_deterministic_resumes_and_loads(tmp_path):
    root = write_dataset(tmp_path / "ds", frames=6)
    a = train_light([root], tmp_path / "a", CFG, epochs=2, batch=8, log=lambda s: None)
    train_light([root], tmp_path / "b", CFG, epochs=1, batch=8, log=lambda s: None)
    logged: list[str] = []
    b = train_light([root], tmp_path / "b", CFG, epochs=2, batch=8, log=logged.append)
    assert [s.split(":")[0] for s in logged if "epoch" in s] == ["light epoch 2/2"]
    assert json.dumps(a) == json.dumps(b) and a["rows"] == 6 and sum(map(sum, a["confusion"])) == 6
    sa = torch.load(tmp_path / "a" / LIGHT_FILE, weights_only=True)["model"]
    sb = torch.load(tmp_path / "b" / LIGHT_FILE, weights_only=True)["model"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    _, thr = load_light(tmp_path / "a")
    assert thr == json.loads((tmp_path / "a" / LIGHT_INFO).read_text())["hazard_threshold"]
    assert load_light(tmp_path / "none") is None


def _red_light_net(top_rows: int) -> LightNet:
    """A light view that sees a red light with a hazard in every frame."""
    net = LightNet(LightConfig(top_rows=top_rows, widths=(4,), grid=(1, 1)))
    last = net.head[-1]
    torch.nn.init.zeros_(last.weight)
    with torch.no_grad():
        last.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 10.0, 0.0, 10.0]))
    return net.eval()


def test_the_driver_takes_its_light_fields_from_the_light_view(tmp_path):
    run = _run(tmp_path)
    off = CheckpointDriver(run, DriverConfig(light_net=False))
    _drive(off, 6)
    save_light(run, _red_light_net(32), {"hazard_threshold": 0.0})
    d = CheckpointDriver(run)
    _drive(d, 6)
    assert d.last_cot.light_state == LightState.RED and d.last_cot.light_hazard
    assert d.last_cot.final_decision == FinalDecision.BRAKE and d.target_kmh == 0.0
    again = CheckpointDriver(run, DriverConfig(light_net=False))
    _drive(again, 6)
    fields = ("light_state", "light_hazard", "final_decision", "target_speed_kmh")
    assert [getattr(again.last_cot, f) for f in fields] == [getattr(off.last_cot, f)
                                                            for f in fields]  # switched off


def test_open_loop_eval_takes_the_light_view_of_the_run(tmp_path):
    from agent.checkpoint import save_model
    from agent.eval_open import main as eval_open
    from tests.agent.test_features import _model

    root = write_dataset(tmp_path / "ds", frames=4)
    model = _model()
    run = tmp_path / "run"
    save_model(run, model, model.cfg, "best.pt")
    save_light(run, _red_light_net(12), {"hazard_threshold": 0.0})
    out = tmp_path / "t.md"
    args = ["--ckpt", str(run / "best.pt"), "--data", str(root), "--split", "test",
            "--out", str(out)]
    eval_open(args)
    table = json.loads(out.with_suffix(".json").read_text())["run + light view"]
    f1 = table["decision_f1"]  # a red light with a hazard everywhere: everything brakes
    assert f1["Brake"] is not None and all(v in (0.0, None) for k, v in f1.items()
                                           if k != "Brake")
    labels = ClipDataset(root, "test", frames=1).labels["light_state"]
    assert table["aspect_accuracy"]["light_state"] == pytest.approx(
        np.mean(labels == int(LightState.RED)))
    eval_open([*args, "--no-light-view"])
    assert not json.loads(out.with_suffix(".json").read_text())["run"]["light_view"]
