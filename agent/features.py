"""Frozen-trunk features of dataset frames, computed once and kept beside the dataset.

A backbone with a frozen per-frame trunk (agent.backbones.PretrainedVideoNet) maps every
dataset frame to the same features in every epoch, so `FeatureClips` computes them once per
split (all V cameras of each row: (rows, V, C, h, w) float16, a .npy file under
`<dataset>/cache/`), then serves clips of them: an epoch costs the trainable part of the
network only. The file's name is a digest of the split's shards (their SHA-256 in the
manifest), the trunk's weights and the resolution, so a changed dataset or trunk never reads
stale features; it is written to a temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from dataset.reader import ClipDataset
from dataset.shards import MANIFEST

CACHE_DIR = "cache"


def trunk_digest(model: torch.nn.Module) -> str:
    """SHA-256 (16 hex) of the frozen trunk's weights and buffers."""
    h = hashlib.sha256()
    for name, t in model.backbone.trunk.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def cache_path(clips: ClipDataset, model: torch.nn.Module) -> Path:
    """Where the features of `clips`' split under `model`'s trunk live."""
    manifest = json.loads((clips.root / MANIFEST).read_text())
    key = {"shards": [s["sha256"] for s in manifest["shards"] if s in clips.shards],
           "cameras": list(clips.cameras), "hw": list(clips.hw),
           "image_hw": list(model.cfg.image_hw), "trunk": trunk_digest(model)}
    if model.backbone.trunk.fine is not None:  # what the trunk outputs, besides its weights
        key["fine"] = model.backbone.trunk.fine
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return clips.root / CACHE_DIR / f"features-{digest}.npy"


def compute_features(clips: ClipDataset, model: torch.nn.Module, path: Path,
                     batch_rows: int = 8, log: Callable[[str], None] | None = None) -> None:
    """Every row's trunk features (rows, V, C, h, w) float16 into the .npy file `path`."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    n, v = len(clips), len(clips.cameras)
    frames = np.empty((batch_rows, v, 3, *clips.hw), np.uint8)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    out = None
    t0 = time.perf_counter()
    model.eval()
    with torch.inference_mode():
        for start in range(0, n, batch_rows):
            rows = range(start, min(start + batch_rows, n))
            for k, r in enumerate(rows):
                clips._decode_row(r, frames[k])
            f = model.frame_features(torch.from_numpy(frames[: len(rows)]).flatten(0, 1))
            f = f.view(len(rows), v, *f.shape[1:]).to(torch.float16).numpy()
            if out is None:
                out = np.lib.format.open_memmap(tmp, "w+", np.float16, (n, *f.shape[1:]))
            out[start:start + len(rows)] = f
            if (start // batch_rows) % 50 == 0 or rows[-1] == n - 1:
                rate = (rows[-1] + 1) / (time.perf_counter() - t0)
                log(f"trunk features {clips.root.name}: {rows[-1] + 1}/{n} frames "
                    f"({rate:.1f} frames/s)")
    if out is None:
        raise ValueError(f"{clips.root}: the split has no rows")
    out.flush()
    del out
    os.replace(tmp, path)


def clip_ok(labels: dict[str, np.ndarray], frames: int, rest_kmh: float = 1.0) -> np.ndarray:
    """(rows,) bool: the clip of the row is real video, i.e. it does not repeat its first
    frame while the ego moves (a scenario's first T-1 rows at speed would show a still
    video of a moving car; at rest a repeated frame is what the camera sees)."""
    return (labels["frame_index"] >= frames - 1) | (labels["ego_speed_kmh"] < rest_kmh)


class FeatureClips(Dataset):
    """Clips of trunk features over one split of one or more datasets (`clips`, ClipDatasets
    at the model's resolution with the model's frame count). An item / batch holds every label
    of the ClipDataset plus "features" float16 (V, T, C, h, w), current frame last; with
    `only_ok` the clips that repeat a frame at speed (`clip_ok`) are left out. Batch it with
    `agent.data.clip_loader` (it uses `FeatureClips.collate`)."""

    def __init__(self, clips: Sequence[ClipDataset], model: torch.nn.Module,
                 only_ok: bool = False, log: Callable[[str], None] | None = None):
        self.parts = list(clips)
        self.features = []
        for c in self.parts:
            path = cache_path(c, model)
            if not path.exists():
                compute_features(c, model, path, log=log)
            self.features.append(np.load(path, mmap_mode="r"))
        self.frames = self.parts[0].frames
        items = []
        for k, c in enumerate(self.parts):
            rows = np.arange(len(c))
            if only_ok:
                rows = rows[clip_ok(c.labels, self.frames)]
            items.append(np.stack([np.full(len(rows), k), rows], axis=1))
        self.items = np.concatenate(items)  # (items, 2): part, row

    def __len__(self) -> int:
        return len(self.items)

    def __getitems__(self, indices: Sequence[int]) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices, np.int64)
        feats, labels = [], {n: [] for n in self.parts[0].labels}
        for part, row in self.items[idx]:
            c = self.parts[part]
            feats.append(self.features[part][c.clip_rows(int(row))].swapaxes(0, 1))
            for n in labels:
                labels[n].append(c.labels[n][row])
        batch = {n: torch.from_numpy(np.stack(v)) for n, v in labels.items()}
        batch["features"] = torch.from_numpy(np.stack(feats))
        return batch

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([i]).items()}

    @staticmethod
    def collate(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return batch


def model_split(data: Sequence[Path], split: str, model: torch.nn.Module, only_ok: bool = False,
                preload: bool = False, log: Callable[[str], None] | None = None) -> Dataset:
    """The split of the dataset folders `data` as `model` takes it: clips of trunk features
    (`FeatureClips`) for a frozen-trunk backbone, else image clips (agent.data.join_clips;
    `preload` decodes every frame once); `only_ok` as `FeatureClips`."""
    from agent.data import join_clips, open_clips

    frozen = hasattr(model.backbone, "frame_features")
    clips = open_clips(data, split, model.cfg, preload and not frozen)
    return FeatureClips(clips, model, only_ok, log) if frozen else join_clips(clips, only_ok)


__all__ = ["FeatureClips", "cache_path", "clip_ok", "compute_features", "model_split",
           "trunk_digest"]
