"""Frozen-trunk features: computed once per dataset frame, found again by their digest, and
served as clips that give the model the outputs its images give."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import torch

from agent.config import get_config
from agent.data import clip_loader, join_clips
from agent.features import FeatureClips, cache_path, clip_ok
from agent.model import DriveCoTAgent, model_inputs
from dataset.reader import ClipDataset
from tests.dataset.helpers import write_dataset

HW = (64, 96)


def _model() -> DriveCoTAgent:
    cfg = get_config("cpu-effnet", pretrained=False, image_hw=HW, n_views=2, views=(),
                     pool_hw=(2, 3))
    torch.manual_seed(0)
    return DriveCoTAgent(cfg).eval()


def test_feature_clips_match_the_model_on_images(tmp_path):
    root = write_dataset(tmp_path / "ds", frames=4)
    model = _model()
    clips = ClipDataset(root, "train", frames=3, size=(HW[1], HW[0]))
    logged: list[str] = []
    fc = FeatureClips([clips], model, log=logged.append)
    path = cache_path(clips, model)
    assert path.exists() and logged and len(fc) == len(clips)
    mtime = path.stat().st_mtime_ns
    FeatureClips([clips], model, log=logged.append)  # found again: not recomputed
    assert path.stat().st_mtime_ns == mtime
    batch = next(iter(clip_loader(fc, batch_size=4)))
    images = next(iter(clip_loader(clips, batch_size=4)))
    assert batch["features"].shape == (4, 2, 3, 320, 2, 3) and batch["features"].dtype == \
        torch.float16
    assert torch.equal(batch["final_decision"], images["final_decision"])
    with torch.inference_mode():
        a = model(*model_inputs(images))
        b = model(*model_inputs(batch))
    assert torch.allclose(a["waypoints"], b["waypoints"], atol=2e-2)
    assert torch.allclose(a["collision_hazard"], b["collision_hazard"], atol=2e-2)
    other = _model()  # another trunk: another cache file
    torch.nn.init.normal_(other.backbone.trunk.net._conv_stem.weight)
    assert cache_path(clips, other) != path
    multi = DriveCoTAgent(replace(model.cfg, multiscale=True))  # same weights, more output
    multi.backbone.trunk.load_state_dict(model.backbone.trunk.state_dict())
    assert cache_path(clips, multi) != path


def test_clips_repeating_a_frame_at_speed_are_left_out(tmp_path):
    root = write_dataset(tmp_path / "ds", frames=4)
    clips = ClipDataset(root, "train", frames=3)
    ok = clip_ok(clips.labels, 3)
    fr, v = clips.labels["frame_index"], clips.labels["ego_speed_kmh"]
    assert np.array_equal(ok, (fr >= 2) | (v < 1.0))
    assert len(join_clips([clips], only_ok=True)) == ok.sum() < len(clips)
    assert join_clips([clips]) is clips
    assert len(FeatureClips([clips], _model(), only_ok=True, log=lambda s: None)) == ok.sum()
    assert len(join_clips([clips, clips])) == 2 * len(clips)


def test_open_loop_eval_of_a_frozen_trunk_run_uses_its_features_and_calibration(tmp_path):
    from agent.calibration import save_calibration
    from agent.checkpoint import save_model
    from agent.eval_open import main as eval_open

    root = write_dataset(tmp_path / "ds", frames=4)
    model = _model()
    run = tmp_path / "run"
    save_model(run, model, model.cfg, "best.pt")
    save_calibration(run, {"thresholds": {"light_hazard": -50.0}})  # always a red light
    out = tmp_path / "t.md"
    eval_open(["--ckpt", str(run / "best.pt"), "--data", str(root), "--split", "test",
               "--out", str(out)])
    table = json.loads(out.with_suffix(".json").read_text())["run"]
    assert table["thresholds"] == {"light_hazard": -50.0}
    f1 = table["decision_f1"]  # everything brakes now: no other decision is ever right
    assert f1["Brake"] is not None and all(v in (0.0, None) for k, v in f1.items()
                                           if k != "Brake")
    assert (root / "cache").is_dir()
    eval_open(["--ckpt", str(run / "best.pt"), "--data", str(root), "--split", "test",
               "--out", str(out), "--no-calibration"])
    assert json.loads(out.with_suffix(".json").read_text())["run"]["thresholds"] is None
