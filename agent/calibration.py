"""Per-head decision thresholds of the binary CoT heads, calibrated on validation data.

A binary head predicts 1 where logit_1 - logit_0 exceeds its threshold, and a class of
agent.decision.CLASS_CUTS (the ahead decision's brake) where its logit exceeds the largest
other one by its threshold (agent.decision).
`calibrate` picks, per head, the threshold that maximises the F1 of the positive class on a
split the checkpoint was not trained on, and `drivecot-train` writes the result as
`calibration.json` beside `best.pt`; the closed-loop driver and `drivecot-eval-open` apply it.
Eval routes never enter it. Again for a run, on other validation data:

    python -m agent.calibration RUN --data DIR [DIR ...] [--split val]
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from agent.decision import BINARY_NAMES, CLASS_CUTS, margin
from agent.model import model_inputs

CALIBRATION_FILE = "calibration.json"


def best_threshold(score: np.ndarray, truth: np.ndarray, max_candidates: int = 2000
                   ) -> tuple[float, float]:
    """(threshold, F1) maximising the F1 of `score > threshold` against the bool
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
    f1 = 2 * (pred & truth).sum(1) / np.maximum(pred.sum(1) + truth.sum(), 1)
    best = np.flatnonzero(f1 == f1.max())
    k = best[np.argmin(np.abs(cands[best]))]
    return float(cands[k]), float(f1[k])


def calibrate(model: nn.Module, loader: DataLoader, device: torch.device) -> dict:
    """{"thresholds": head -> logit-difference threshold, "f1": head -> F1 there,
    "f1_argmax": head -> F1 of the plain argmax, "positives": head -> count, "samples": N}
    over the loader's samples."""
    cuts = {n: (n, 1) for n in BINARY_NAMES} | CLASS_CUTS  # key -> (head, class)
    diffs: dict[str, list[np.ndarray]] = {n: [] for n in cuts}
    truth: dict[str, list[np.ndarray]] = {n: [] for n in cuts}
    model.eval()
    with torch.inference_mode():
        for batch in loader:
            batch = {k: v.to(device) for k, v in batch.items()}
            out = model(*model_inputs(batch))
            for n, (head, c) in cuts.items():
                diffs[n].append(margin(out[head], c).cpu().numpy())
                truth[n].append(batch[head].cpu().numpy() == c)
    result: dict = {"thresholds": {}, "f1": {}, "f1_argmax": {}, "positives": {}}
    for n in cuts:
        d, t = np.concatenate(diffs[n]), np.concatenate(truth[n])
        thr, f1 = best_threshold(d, t)
        pred0 = d > 0
        result["thresholds"][n] = thr
        result["f1"][n] = round(f1, 4)
        result["f1_argmax"][n] = round(2 * float((pred0 & t).sum()) / max(
            int(pred0.sum()) + int(t.sum()), 1), 4)
        result["positives"][n] = int(t.sum())
    result["samples"] = len(d)
    return result


def save_calibration(run: Path, calibration: dict) -> None:
    (Path(run) / CALIBRATION_FILE).write_text(json.dumps(calibration, indent=1))


def load_thresholds(run: Path) -> dict[str, float] | None:
    """The thresholds of the run's calibration.json; None when the run has none."""
    path = Path(run) / CALIBRATION_FILE
    if not path.exists():
        return None
    return {k: float(v) for k, v in json.loads(path.read_text())["thresholds"].items()}


def main(argv: list[str] | None = None) -> None:
    """Calibrate RUN/best.pt on the split of the datasets and write RUN/calibration.json."""
    import argparse
    import sys

    from agent.checkpoint import load_model
    from agent.data import clip_loader
    from agent.features import model_split

    ap = argparse.ArgumentParser(prog="python -m agent.calibration", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path)
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--batch-size", type=int, default=32)
    a = ap.parse_args(argv)
    model = load_model(a.run / "best.pt")
    data = model_split(a.data, a.split, model)
    cal = calibrate(model, clip_loader(data, batch_size=a.batch_size), torch.device("cpu"))
    save_calibration(a.run, cal)
    print(json.dumps(cal), file=sys.stderr)


if __name__ == "__main__":
    main()


__all__ = ["CALIBRATION_FILE", "best_threshold", "calibrate", "load_thresholds",
           "save_calibration"]
