"""Dataset generation speed: `drivecot-generate` on the built-in train set's first scenarios,
2 workers (process pool), six cameras at 704x384, LiDAR on, into a temporary folder.

Measures the whole run as a user sees it (pool start, map builds, the expert, rendering, JPEG
and Parquet writing, splits and packing). Prints one JSON object as its last line:
samples_per_s, real_time_factor (simulated s of all jobs per wall s), peak_rss_gib_per_worker,
minutes_for_36k_samples (36K: the paper's dataset size) and context. Targets (issue 6):
samples_per_s >= 20, peak_rss_gib_per_worker <= 1.5.
"""

from __future__ import annotations

import argparse
import io
import json
import tempfile
import time
from pathlib import Path

from dataset.config import GenerateConfig
from dataset.generate import generate
from scenarios.route_sets import builtin_routes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    routes = builtin_routes("train")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        log = io.StringIO()
        s = generate(routes, "train", Path(tmp) / "ds", GenerateConfig(), workers=a.workers,
                     limit=a.scenarios, stream=log)
        wall = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in (Path(tmp) / "ds").rglob("*.parquet"))
    rate = s["samples"] / wall
    sim_s = s["sim_s_total"]
    print(json.dumps({"samples_per_s": round(rate, 2), "real_time_factor": round(sim_s / wall, 2),
                      "peak_rss_gib_per_worker": s["peak_rss_gib_per_worker"],
                      "minutes_for_36k_samples": round(36000 / rate / 60, 1),
                      "samples": s["samples"], "scenarios": s["scenarios"],
                      "workers": a.workers, "wall_s": round(wall, 1),
                      "mb_per_sample": round(size / max(s["samples"], 1) / 1e6, 3),
                      "failed": len(s["failed"])}))


if __name__ == "__main__":
    main()
