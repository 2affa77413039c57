"""Calibrated thresholds of the binary heads: the F1-optimal cut of the logit difference."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.utils.data import DataLoader

from agent.calibration import best_threshold, calibrate, load_thresholds, save_calibration
from agent.decision import BINARY_NAMES, CLASS_CUTS
from agent.model import DriveCoTAgent
from tests.agent.helpers import SyntheticDataset, tiny_config


def test_best_threshold_separates_shifted_scores():
    rng = np.random.default_rng(0)
    truth = rng.random(400) < 0.2
    score = np.where(truth, 3.0, 1.0) + rng.normal(0, 0.3, 400)  # every score above 0
    thr, f1 = best_threshold(score, truth)
    assert 1.5 < thr < 2.5 and f1 > 0.95
    all_positive = 2 * truth.sum() / (len(truth) + truth.sum())  # the argmax: all called
    assert f1 > all_positive + 0.3
    thr0, f1_0 = best_threshold(score, np.zeros_like(truth))
    assert thr0 == 0.0 and math.isnan(f1_0)  # no positive: the argmax, F1 undefined


def test_calibrate_a_model_and_round_trip(tmp_path):
    model = DriveCoTAgent(tiny_config())
    cal = calibrate(model, DataLoader(SyntheticDataset(12), batch_size=4), torch.device("cpu"))
    assert set(cal["thresholds"]) == {*BINARY_NAMES, *CLASS_CUTS} and cal["samples"] == 12
    for n in cal["thresholds"]:
        if cal["positives"][n]:
            assert cal["f1"][n] >= cal["f1_argmax"][n]  # 0 is a candidate: never worse
    save_calibration(tmp_path, cal)
    assert load_thresholds(tmp_path) == cal["thresholds"]
    assert load_thresholds(tmp_path / "none") is None
