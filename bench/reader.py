"""Data loading speed: clips per second of a 2-worker DataLoader over ClipDataset against the
raw rate of decoding the same clips' JPEGs (already in memory) in 2 processes, in one run.

Data: --data DIR, or a small dataset generated into a temporary folder (six cameras at
704x384, built-in train scenarios). Clips: six views x 3 frames at the stored size, shuffled,
batch 8. Prints one JSON object as its last line: clips_per_s, raw_decode_clips_per_s, ratio
(target >= 0.8, issue 6) and context.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import io
import json
import multiprocessing as mp
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader

from dataset.config import GenerateConfig
from dataset.generate import generate
from dataset.reader import ClipDataset, decode_jpeg
from scenarios.route_sets import builtin_routes

_JPEGS: list[list[bytes]] = []  # per clip: its JPEGs (module global: shared by fork)


def _decode_clips(idx: list[int]) -> int:
    cv2.setNumThreads(1)
    for i in idx:
        for b in _JPEGS[i]:
            decode_jpeg(b)
    return len(idx)


def raw_rate(ds: ClipDataset, order: np.ndarray, workers: int) -> float:
    """Clips/s of decoding the clips' JPEGs, bytes in memory, `workers` forked processes."""
    _JPEGS.clear()
    for i in order:
        clip = []
        for r in ds.clip_rows(int(i)):
            shard, group, row = ds.where[r]
            t = ds._group(int(shard), int(group))
            clip += [t.column(c)[int(row)].as_py() for c in ds.cameras]
        _JPEGS.append(clip)
    chunks = [list(range(k, len(order), workers)) for k in range(workers)]
    with mp.get_context("fork").Pool(workers) as pool:
        t0 = time.perf_counter()
        n = sum(pool.map(_decode_clips, chunks))
        return n / (time.perf_counter() - t0)


def loader_rate(ds: ClipDataset, clips: int, workers: int) -> float:
    g = torch.Generator().manual_seed(0)
    dl = DataLoader(ds, batch_size=8, shuffle=True, num_workers=workers, generator=g,
                    persistent_workers=False, prefetch_factor=4, collate_fn=ClipDataset.collate)
    it = iter(dl)
    next(it)  # workers started and warm
    t0 = time.perf_counter()
    n = 0
    while n < clips:
        try:
            n += len(next(it)["images"])
        except StopIteration:
            it = iter(dl)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--clips", type=int, default=160)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = a.data
        if data is None:
            data = Path(tmp) / "ds"
            generate(builtin_routes("train"), "train", data, GenerateConfig(lidar=False),
                     workers=2, limit=6, stream=io.StringIO())
        ds = ClipDataset(data, "train")
        order = np.random.default_rng(0).permutation(len(ds))[: a.clips]
        loader = loader_rate(ds, a.clips, a.workers)
        raw = raw_rate(ds, order, a.workers)
    print(json.dumps({"clips_per_s": round(loader, 2), "raw_decode_clips_per_s": round(raw, 2),
                      "ratio": round(loader / raw, 3), "workers": a.workers,
                      "views": len(ds.cameras), "frames": ds.frames, "samples": len(ds)}))


if __name__ == "__main__":
    main()
