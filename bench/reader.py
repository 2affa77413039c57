"""Data loading speed: clips per second of a 2-worker DataLoader over ClipDataset, built as
training builds it (`agent.data.clip_loader`, persistent workers, drop_last), against the raw
rate of decoding the same clips' JPEGs (already in memory) in 2 processes, in one run:
`--rounds` alternating rounds of each over the same clips, so that both see the same machine.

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

from agent.data import clip_loader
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


def clip_jpegs(ds: ClipDataset, order: np.ndarray) -> list[list[bytes]]:
    """Per clip of `order`: the JPEG bytes of its views x frames."""
    out = []
    for i in order:
        clip = []
        for r in ds.clip_rows(int(i)):
            shard, group, row = ds.where[r]
            t = ds._group(int(shard), int(group))
            clip += [t.column(c)[int(row)].as_py() for c in ds.cameras]
        out.append(clip)
    return out


def raw_round(pool, epochs: int, workers: int) -> float:
    """Seconds for `workers` forked processes to decode every clip of _JPEGS `epochs` times."""
    idx = list(range(len(_JPEGS))) * epochs
    t0 = time.perf_counter()
    pool.map(_decode_clips, [idx[k::workers] for k in range(workers)])
    return time.perf_counter() - t0


def loader_round(dl: DataLoader, epochs: int) -> tuple[int, float]:
    """Clips loaded in `epochs` epochs of `dl` and the seconds it took (workers persist: they
    are idle between rounds, with nothing prefetched)."""
    t0 = time.perf_counter()
    n = sum(len(b["images"]) for _ in range(epochs) for b in dl)
    return n, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=2, help="passes over the dataset per round")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = a.data
        if data is None:
            data = Path(tmp) / "ds"
            generate(builtin_routes("train"), "train", data, GenerateConfig(lidar=False),
                     workers=2, limit=6, stream=io.StringIO())
        ds = ClipDataset(data, "train")
        _JPEGS[:] = clip_jpegs(ds, np.random.default_rng(0).permutation(len(ds)))
        dl = clip_loader(ds, batch_size=8, shuffle=True, num_workers=a.workers,
                         generator=torch.Generator().manual_seed(0), prefetch_factor=4,
                         drop_last=True)
        loader_round(dl, 2)  # workers started, their shared-memory slots allocated
        loaded = loader_s = raw_s = 0.0
        with mp.get_context("fork").Pool(a.workers) as pool:
            for _ in range(a.rounds):  # alternating, so both see the same machine
                raw_s += raw_round(pool, a.epochs, a.workers)
                n, s = loader_round(dl, a.epochs)
                loaded, loader_s = loaded + n, loader_s + s
        del dl
    loader, raw = loaded / loader_s, a.rounds * a.epochs * len(ds) / raw_s
    print(json.dumps({"clips_per_s": round(loader, 2), "raw_decode_clips_per_s": round(raw, 2),
                      "ratio": round(loader / raw, 3), "workers": a.workers,
                      "views": len(ds.cameras), "frames": ds.frames, "samples": len(ds)}))


if __name__ == "__main__":
    main()
