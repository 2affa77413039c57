"""Open-loop evaluation (the paper's Table 2) of trained checkpoints on a dataset split:
`drivecot-eval-open --ckpt RUN/best.pt --data DIR [--split val] [--compare RUN2/best.pt]`."""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from agent.calibration import load_thresholds
from agent.checkpoint import load_model, run_and_weights
from agent.data import clip_loader
from agent.decision import DECISION_INPUTS, final_decisions, predicted_classes, prior_thresholds
from agent.features import FeatureClips, model_split
from agent.light import light_split, load_light, predict, with_light_view
from agent.metrics import DECISION_NAMES, PATH_NAMES, open_loop_table
from agent.model import model_inputs


def collect(model: nn.Module, loader: DataLoader, device: torch.device,
            thresholds: Mapping[str, float] | None = None,
            light: tuple[dict[str, np.ndarray], float] | None = None) -> dict[str, np.ndarray]:
    """Predictions and labels over a loader: final_pred / final_gt (N,), pred_wp / gt_wp
    (N, L, 2), path_class (N,), and "pred:<aspect>" / "gt:<aspect>" (N,) for every CoT class
    head of the model. Classes as the driver predicts them (`agent.decision.
    predicted_classes`): the argmax, or the binary heads' `thresholds` (a calibration or the
    focal-alpha prior correction). `light`: the light view's logits of the loader's rows, in
    its order, and its hazard threshold, which replace the model's light heads
    (agent.light.with_light_view)."""
    parts: dict[str, list[np.ndarray]] = {}
    model.eval()
    seen, thr = 0, thresholds
    with torch.inference_mode():
        for batch in loader:
            batch = {k: v.to(device) for k, v in batch.items()}
            out = model(*model_inputs(batch))
            if light is not None:
                n = len(batch["final_decision"])
                logits = {k: torch.from_numpy(v[seen:seen + n]).to(device)
                          for k, v in light[0].items()}
                out, thr = with_light_view(out, thresholds, logits, light[1])
                seen += n
            final, _ = final_decisions(out, {k: batch[k] for k in DECISION_INPUTS}, thr)
            classes = predicted_classes(out, thr)
            rows = {"final_pred": final, "final_gt": batch["final_decision"],
                    "pred_wp": out["waypoints"], "gt_wp": batch["waypoints"],
                    "path_class": batch["path_class"]}
            for name in model.class_heads:
                if name != "final_decision":
                    rows[f"pred:{name}"] = classes[name]
                    rows[f"gt:{name}"] = batch[name]
            for k, v in rows.items():
                parts.setdefault(k, []).append(v.float().cpu().numpy() if torch.is_tensor(v)
                                               else v)
    return {k: np.concatenate(v) for k, v in parts.items()}


def evaluate(model: nn.Module, loader: DataLoader, device: torch.device,
             thresholds: Mapping[str, float] | None = None,
             light: tuple[dict[str, np.ndarray], float] | None = None) -> dict:
    """`agent.metrics.open_loop_table` of the model's predictions over the loader (`collect`)."""
    c = collect(model, loader, device, thresholds, light)
    aspects = [k.split(":", 1)[1] for k in c if k.startswith("pred:")]
    return open_loop_table(c["final_pred"], c["final_gt"], c["pred_wp"], c["gt_wp"],
                           c["path_class"], {a: c[f"pred:{a}"] for a in aspects},
                           {a: c[f"gt:{a}"] for a in aspects})


PAPER: dict[str, dict] = {
    "paper DriveCoT-Agent": {
        "decision_f1": dict(zip(DECISION_NAMES, (0.87, 0.81, 0.75, 0.72, 0.83, 0.84),
                                strict=True)),
        "path_accuracy_pct": dict(zip(PATH_NAMES, (87.2, 76.1, 79.8), strict=True))},
    "paper direct decision": {
        "decision_f1": dict(zip(DECISION_NAMES, (0.61, 0.59, 0.32, 0.50, 0.31, 0.41),
                                strict=True)),
        "path_accuracy_pct": dict(zip(PATH_NAMES, (84.1, 74.2, 75.1), strict=True))}}
"""The paper's Table 2 (REFERENCE.md section 3), for side-by-side tables."""


def macro_f1(table: dict) -> float:
    """Mean F1 over the decision classes present in a `open_loop_table` result."""
    vals = [v for v in table["decision_f1"].values() if v is not None]
    return float(np.mean(vals)) if vals else 0.0


def markdown(tables: dict[str, dict], split: str) -> str:
    """Table 2 with one column per result (ours, then the paper's): F1 per final decision,
    path accuracy (%) per path class, accuracy per CoT aspect (ours only)."""
    cols = list(tables) + list(PAPER)
    allt = tables | PAPER

    def cell(t: dict, group: str, key: str) -> str:
        v = t.get(group, {}).get(key)
        if v is None:
            return "-"
        if group == "decision_f1":
            return f"{v:.2f}"
        return f"{v:.1f}" if group == "path_accuracy_pct" else f"{100 * v:.1f}"

    lines = [f"Open loop, split `{split}`" + "".join(
        f", {n}: {t['samples']} samples" for n, t in tables.items()), "",
        "| metric | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    aspects = sorted({a for t in tables.values() for a in t.get("aspect_accuracy", {})})
    for group, keys, label in (("decision_f1", DECISION_NAMES, "F1 {}"),
                               ("path_accuracy_pct", PATH_NAMES, "path acc. % {}"),
                               ("aspect_accuracy", aspects, "accuracy % {}")):
        for k in keys:
            lines.append(f"| {label.format(k)} | " + " | ".join(cell(allt[c], group, k)
                                                                for c in cols) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """`drivecot-eval-open --ckpt RUN/best.pt --data DIR [--split val] [--compare RUN2/best.pt
    ...] [--out FILE.md]`: prints the JSON of every checkpoint and the markdown table, and
    writes both (FILE.md and FILE.json; default next to the first checkpoint)."""
    ap = argparse.ArgumentParser(description=main.__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--ckpt", type=Path, required=True,
                    help="a run folder of drivecot-train or a .pt file in one (RUN/best.pt)")
    ap.add_argument("--compare", type=Path, nargs="*", default=[],
                    help="more checkpoints for the same table")
    ap.add_argument("--split", default="val")
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--prior-correction", action="store_true",
                    help="undo the focal alpha weighting of the binary heads before argmax")
    ap.add_argument("--no-calibration", action="store_true",
                    help="argmax, not the run's calibration.json thresholds")
    ap.add_argument("--no-light-view", action="store_true",
                    help="the main network's light heads even where the run has a light view")
    args = ap.parse_args(argv)
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    tables: dict[str, dict] = {}
    for ckpt in [args.ckpt, *args.compare]:
        model = load_model(ckpt, device).to(device)
        data = model_split([args.data], args.split, model)
        batches = clip_loader(data, batch_size=args.batch_size, num_workers=0 if isinstance(
            data, FeatureClips) else args.workers)  # cached trunk features: in memory
        run, _ = run_and_weights(ckpt)
        name = f"{run.name}{' (direct)' if model.cfg.direct_decision else ''}"
        thresholds = (prior_thresholds(model.cfg.focal_alpha) if args.prior_correction
                      else None if args.no_calibration else load_thresholds(run))
        view = None if args.no_light_view else load_light(run)
        light = None
        if view is not None:
            crops, _, where = light_split([args.data], args.split, view[0].cfg)
            if len(where) != len(data):
                raise ValueError(f"{args.data}: {len(where)} light-view rows for {len(data)} "
                                 f"clips of split {args.split!r}")
            light = predict(view[0].to("cpu"), crops, where), view[1]
            name += " + light view"
        tables[name] = evaluate(model, batches, device, thresholds, light) | {
            "ckpt": str(ckpt), "thresholds": thresholds, "light_view": light is not None}
        print(json.dumps(tables[name] | {"split": args.split}))
    md = markdown(tables, args.split)
    print(md)
    out = args.out or run_and_weights(args.ckpt)[0] / f"eval_open_{args.split}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(md)
    out.with_suffix(".json").write_text(json.dumps(tables, indent=1))


if __name__ == "__main__":
    main()
