"""`drivecot-stats DIR [--out OUT]`: the dataset's distributions, per split, as PNG charts and a
summary (like the paper's dataset figures).

Reads only label columns (`scenario_id`, `ego_speed_kmh` and the CoT classification fields of
`schema.CLASS_FIELDS`) of the shards the manifest lists, never the JPEG or LiDAR columns, and the
scenario records of meta/scenarios.parquet. Writes to OUT (default DIR/stats):
  ego_speed.png    share of samples per 10 km/h bin of ego speed, per split
  scenarios.png    scenarios per type, weather and time of day, per split
  cot_labels.png   share of samples per class of every classification field, per split
  decisions.png    the ahead decision and the final decision panels of cot_labels.png
  summary.json / summary.txt  rows and scenarios per split, class frequencies per split, the
                   share of samples above 60 km/h, the largest class-share difference between
                   splits
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from dataset import schema
from dataset.plots import bar_chart, grid, save_png

SPEED_BIN_KMH = 10.0
FAST_KMH = 60.0
LABELS: tuple[str, ...] = ("scenario_id", "ego_speed_kmh", *schema.CLASS_FIELDS)
META: tuple[str, ...] = ("type", "weather", "time_of_day")
TIMES_OF_DAY = ("day", "sunset", "night")
Columns = dict[str, np.ndarray]


def read_labels(root: Path, manifest: dict) -> dict[str, Columns]:
    """Label columns of every shard in the manifest, concatenated per split (manifest order)."""
    parts: dict[str, list] = {}
    for entry in manifest["shards"]:
        parts.setdefault(entry["split"], []).append(
            pq.read_table(root / entry["path"], columns=list(LABELS)))
    return {split: {c: np.concatenate([t.column(c).to_numpy() for t in tables])
                    for c in LABELS} for split, tables in parts.items()}


def class_names(features: dict, name: str) -> dict[int, str]:
    """Class index -> name of a classification field: the feature's "names" (JSON keys are
    strings), false / true for flags."""
    if name in schema.FLAGS:
        return {0: "false", 1: "true"}
    return {int(k): v for k, v in features[name]["names"].items()}


def _count(values: Sequence, names: Mapping) -> dict[str, int]:
    """Counts by name of each value in `names` (value -> name; zeros kept, in its order), then
    of any other value (by str)."""
    c = Counter(values)
    return {names[v]: c.pop(v, 0) for v in names} | {str(v): n for v, n in c.items()}


def _shares(counts: dict[str, int]) -> dict[str, float]:
    total = sum(counts.values())
    return {k: (n / total if total else 0.0) for k, n in counts.items()}


def class_frequencies(labels: dict[str, Columns], features: dict) -> dict[str, dict]:
    """field -> split -> class name -> samples."""
    return {name: {split: _count(cols[name].astype(int).tolist(), class_names(features, name))
                   for split, cols in labels.items()} for name in schema.CLASS_FIELDS}


def largest_difference(freq: dict[str, dict]) -> dict:
    """The (field, class) whose share of samples differs most between two splits."""
    best = {"field": None, "class": None, "difference": 0.0, "shares": {}}
    for name, per_split in freq.items():
        shares = {s: _shares(c) for s, c in per_split.items() if sum(c.values())}
        for cls in dict.fromkeys(k for c in shares.values() for k in c):
            v = {s: sh.get(cls, 0.0) for s, sh in shares.items()}
            diff = max(v.values()) - min(v.values())
            if diff > best["difference"]:
                best = {"field": name, "class": cls, "difference": diff, "shares": v}
    return best


def speed_bins(labels: dict[str, Columns]) -> tuple[list[str], dict[str, list[int]]]:
    """Bin names ("0-10", ...) and samples per 10 km/h bin per split (negative speeds in the
    first bin)."""
    speeds = {s: np.maximum(c["ego_speed_kmh"].astype(float), 0.0) for s, c in labels.items()}
    top = max((float(v.max()) for v in speeds.values() if len(v)), default=0.0)
    n = max(math.floor(top / SPEED_BIN_KMH) + 1, 1)
    edges = np.arange(n + 1) * SPEED_BIN_KMH
    names = [f"{edges[k]:.0f}-{edges[k + 1]:.0f}" for k in range(n)]
    counts = {s: np.bincount((v // SPEED_BIN_KMH).astype(int), minlength=n).tolist()
              for s, v in speeds.items()}
    return names, counts


def summarise(root: Path) -> dict:
    """Everything summary.json holds (see the module docstring), from the dataset at `root`."""
    info = json.loads((root / "meta" / "info.json").read_text())
    manifest = json.loads((root / "meta" / "manifest.json").read_text())
    labels = read_labels(root, manifest)
    order = list(info.get("splits", {})) + [s for s in labels if s not in info.get("splits", {})]
    labels = {s: labels[s] for s in order if s in labels}
    scen = pq.read_table(root / "meta" / "scenarios.parquet", columns=["split", *META])
    scen_split = scen.column("split").to_pylist()
    meta_counts = {}
    for m in META:
        vals = scen.column(m).to_pylist()
        first = TIMES_OF_DAY if m == "time_of_day" else [v for v, _ in Counter(vals).most_common()]
        meta_counts[m] = {s: _count([v for v, vs in zip(vals, scen_split, strict=True)
                                     if vs == s], {v: v for v in first}) for s in order}
    freq = class_frequencies(labels, info["features"])
    bins, per_bin = speed_bins(labels)
    speed = {s: c["ego_speed_kmh"].astype(float) for s, c in labels.items()}
    rows = {s: len(v) for s, v in speed.items()}
    fast = {s: float(np.mean(v > FAST_KMH)) if len(v) else 0.0 for s, v in speed.items()}
    all_speeds = np.concatenate(list(speed.values())) if speed else np.zeros(0)
    return {
        "rows": sum(rows.values()), "rows_per_split": rows,
        "scenarios": len(scen_split),
        "scenarios_per_split": {s: scen_split.count(s) for s in order},
        "scenarios_in_shards_per_split": {s: len(set(c["scenario_id"].tolist()))
                                          for s, c in labels.items()},
        "fast_threshold_kmh": FAST_KMH,
        "fast_share": float(np.mean(all_speeds > FAST_KMH)) if len(all_speeds) else 0.0,
        "fast_share_per_split": fast,
        "class_frequencies": freq,
        "largest_split_difference": largest_difference(freq),
        "scenario_meta": meta_counts,
        "ego_speed_bins_kmh": bins,
        "ego_speed_per_bin": per_bin,
    }


def summary_text(s: dict) -> str:
    """The summary as readable lines."""
    lines = [f"rows: {s['rows']}  " + "  ".join(f"{k} {v}" for k, v in s["rows_per_split"].items()),
             f"scenarios: {s['scenarios']}  "
             + "  ".join(f"{k} {v}" for k, v in s["scenarios_per_split"].items()),
             f"samples above {s['fast_threshold_kmh']:.0f} km/h: {100 * s['fast_share']:.1f}%  "
             + "  ".join(f"{k} {100 * v:.1f}%" for k, v in s["fast_share_per_split"].items())]
    d = s["largest_split_difference"]
    if d["field"] is not None:
        lines.append(f"largest split difference: {d['field']}={d['class']} "
                     f"{100 * d['difference']:.1f} points ("
                     + ", ".join(f"{k} {100 * v:.1f}%" for k, v in d["shares"].items()) + ")")
    lines.append("class frequencies (samples, share of the split):")
    for name, per_split in s["class_frequencies"].items():
        lines.append(f"  {name}")
        for split, counts in per_split.items():
            lines.append(f"    {split:<6}" + "  ".join(
                f"{k} {n} ({100 * sh:.1f}%)" for (k, n), sh in
                zip(counts.items(), _shares(counts).values(), strict=True)))
    for m, per_split in s["scenario_meta"].items():
        lines.append(f"scenarios by {m}:")
        for split, counts in per_split.items():
            lines.append(f"    {split:<6}" + "  ".join(f"{k} {n}" for k, n in counts.items()))
    return "\n".join(lines) + "\n"


def _percent(per_split: dict[str, dict[str, int]]) -> tuple[list[str], dict[str, list[float]]]:
    cats = list(next(iter(per_split.values()), {}))
    return cats, {s: [100 * _shares(c)[k] for k in cats] for s, c in per_split.items()}


def write_plots(out: Path, summary: dict) -> list[Path]:
    """The four PNG charts of a summary; returns their paths."""
    speed = {s: [100 * n / max(sum(c), 1) for n in c]
             for s, c in summary["ego_speed_per_bin"].items()}
    panels = {f: bar_chart(f, *_percent(per_split), "share of samples (%)")
              for f, per_split in summary["class_frequencies"].items()}
    images = {
        "ego_speed.png": bar_chart("Ego speed", summary["ego_speed_bins_kmh"], speed,
                                   "share of samples (%)", "ego speed (km/h)"),
        "scenarios.png": grid([bar_chart(f"Scenarios by {m.replace('_', ' ')}",
                                         list(next(iter(c.values()), {})),
                                         {s: list(v.values()) for s, v in c.items()},
                                         "scenarios")
                               for m, c in summary["scenario_meta"].items()], 1),
        "cot_labels.png": grid(list(panels.values()), 4),
        "decisions.png": grid([panels["ahead_decision"], panels["final_decision"]], 2),
    }
    for name, img in images.items():
        save_png(out / name, img)
    return [out / n for n in images]


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: write the charts and summary of dataset DIR to OUT and print the summary."""
    p = argparse.ArgumentParser(prog="drivecot-stats", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", type=Path, help="dataset folder (holds meta/ and data/)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default DIR/stats)")
    a = p.parse_args(argv)
    out = a.out if a.out is not None else a.dir / "stats"
    summary = summarise(a.dir)
    write_plots(out, summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    text = summary_text(summary)
    (out / "summary.txt").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
