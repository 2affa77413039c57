"""Per-head decision thresholds of the binary CoT heads, calibrated on validation data.

A binary head predicts 1 where logit_1 - logit_0 exceeds its threshold (agent.decision).
`calibrate` picks, per head, the threshold that maximises the F1 of the positive class on a
split the checkpoint was not trained on (the collision hazard under the rule it is used with:
the actor head must name an actor), and `drivecot-train` writes the result as
`calibration.json` beside `best.pt`; the closed-loop driver and `drivecot-eval-open` apply it.
Eval routes never enter it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from agent.decision import BINARY_NAMES
from agent.model import model_inputs

CALIBRATION_FILE = "calibration.json"


def best_threshold(score: np.ndarray, truth: np.ndarray, gate: np.ndarray | None = None,
                   max_candidates: int = 2000) -> tuple[float, float]:
    """(threshold, F1) maximising the F1 of `score > threshold` (& `gate`) against the bool
    `truth` (N,). Candidates: 0.0 (the argmax) and the midpoints of the sorted distinct scores
    (thinned to `max_candidates` quantiles); ties go to the threshold closest to 0; (0.0, nan)
    when the split has no positive."""
    if not truth.any():
        return 0.0, float("nan")
    u = np.unique(score)
    if len(u) > max_candidates:
        u = np.quantile(u, np.linspace(0.0, 1.0, max_candidates))
    cands = np.concatenate([[0.0], (u[1:] + u[:-1]) / 2])
    pred = score[None, :] > cands[:, None]
    if gate is not None:
        pred &= gate[None, :]
    f1 = 2 * (pred & truth).sum(1) / np.maximum(pred.sum(1) + truth.sum(), 1)
    best = np.flatnonzero(f1 == f1.max())
    k = best[np.argmin(np.abs(cands[best]))]
    return float(cands[k]), float(f1[k])


def calibrate(model: nn.Module, loader: DataLoader, device: torch.device) -> dict:
    """{"thresholds": head -> logit-difference threshold, "f1": head -> F1 there,
    "f1_argmax": head -> F1 of the plain argmax, "positives": head -> count, "samples": N}
    over the loader's samples."""
    diffs: dict[str, list[np.ndarray]] = {n: [] for n in BINARY_NAMES}
    truth: dict[str, list[np.ndarray]] = {n: [] for n in BINARY_NAMES}
    actor: list[np.ndarray] = []
    model.eval()
    with torch.inference_mode():
        for batch in loader:
            batch = {k: v.to(device) for k, v in batch.items()}
            out = model(*model_inputs(batch))
            for n in BINARY_NAMES:
                diffs[n].append((out[n][:, 1] - out[n][:, 0]).float().cpu().numpy())
                truth[n].append(batch[n].cpu().numpy() > 0)
            actor.append(out["collision_actor"].argmax(1).cpu().numpy() != 0)
    result: dict = {"thresholds": {}, "f1": {}, "f1_argmax": {}, "positives": {}}
    has_actor = np.concatenate(actor)
    for n in BINARY_NAMES:
        d, t = np.concatenate(diffs[n]), np.concatenate(truth[n])
        gate = has_actor if n == "collision_hazard" else np.ones_like(t)
        thr, f1 = best_threshold(d, t, gate)
        pred0 = (d > 0) & gate
        result["thresholds"][n] = thr
        result["f1"][n] = round(f1, 4)
        result["f1_argmax"][n] = round(2 * float((pred0 & t).sum()) / max(
            int(pred0.sum()) + int(t.sum()), 1), 4)
        result["positives"][n] = int(t.sum())
    result["samples"] = len(has_actor)
    return result


def save_calibration(run: Path, calibration: dict) -> None:
    (Path(run) / CALIBRATION_FILE).write_text(json.dumps(calibration, indent=1))


def load_thresholds(run: Path) -> dict[str, float] | None:
    """The thresholds of the run's calibration.json; None when the run has none."""
    path = Path(run) / CALIBRATION_FILE
    if not path.exists():
        return None
    return {k: float(v) for k, v in json.loads(path.read_text())["thresholds"].items()}


__all__ = ["CALIBRATION_FILE", "best_threshold", "calibrate", "load_thresholds",
           "save_calibration"]
