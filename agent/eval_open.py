"""Open-loop evaluation (the paper's Table 2) of a trained run on a dataset split:
`drivecot-eval-open --data DIR --run RUN [--split val]` prints one JSON object."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from agent.checkpoint import load_model
from agent.data import open_split
from agent.decision import DECISION_INPUTS, final_decisions
from agent.metrics import open_loop_table
from agent.model import model_inputs


def collect(model: nn.Module, loader: DataLoader, device: torch.device) -> dict[str, np.ndarray]:
    """Predictions and labels over a loader: final_pred / final_gt (N,), pred_wp / gt_wp
    (N, L, 2), path_class (N,), and "pred:<aspect>" / "gt:<aspect>" (N,) for every CoT class
    head of the model."""
    parts: dict[str, list[np.ndarray]] = {}
    model.eval()
    with torch.inference_mode():
        for batch in loader:
            batch = {k: v.to(device) for k, v in batch.items()}
            out = model(*model_inputs(batch))
            final, _ = final_decisions(out, {k: batch[k] for k in DECISION_INPUTS})
            rows = {"final_pred": final, "final_gt": batch["final_decision"],
                    "pred_wp": out["waypoints"], "gt_wp": batch["waypoints"],
                    "path_class": batch["path_class"]}
            for name in model.class_heads:
                if name != "final_decision":
                    rows[f"pred:{name}"] = out[name].argmax(dim=1)
                    rows[f"gt:{name}"] = batch[name]
            for k, v in rows.items():
                parts.setdefault(k, []).append(v.float().cpu().numpy() if torch.is_tensor(v)
                                               else v)
    return {k: np.concatenate(v) for k, v in parts.items()}


def evaluate(model: nn.Module, loader: DataLoader, device: torch.device) -> dict:
    """`agent.metrics.open_loop_table` of the model's predictions over the loader."""
    c = collect(model, loader, device)
    aspects = [k.split(":", 1)[1] for k in c if k.startswith("pred:")]
    return open_loop_table(c["final_pred"], c["final_gt"], c["pred_wp"], c["gt_wp"],
                           c["path_class"], {a: c[f"pred:{a}"] for a in aspects},
                           {a: c[f"gt:{a}"] for a in aspects})


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--run", type=Path, required=True, help="run folder of drivecot-train")
    ap.add_argument("--split", default="val")
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    model = load_model(args.run, device).to(device)
    loader = DataLoader(open_split(args.data, args.split, model.cfg.n_frames, model.cfg.image_hw),
                        batch_size=args.batch_size, num_workers=args.workers)
    print(json.dumps(evaluate(model, loader, device) | {"split": args.split,
                                                          "run": str(args.run)}))


if __name__ == "__main__":
    main()
