"""Where the agent's command-line tools get their samples: the dataset reader's clips."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from torch.utils.data import ConcatDataset, DataLoader, Dataset, Subset

from agent.config import AgentConfig


def _reader() -> ModuleType:
    try:
        from dataset import reader
    except ImportError as e:
        raise SystemExit(f"the dataset reader (dataset/reader.py) is not available: {e}") from e
    return reader


def open_split(data: Path, split: str, n_frames: int,
               image_hw: tuple[int, int] | None = None, preload: bool = False,
               cameras: Sequence[str] = ()) -> Dataset:
    """The clips (batch contract of agent.model.MODEL_INPUTS and the label fields) of one split
    of the dataset folder `data`, read by `dataset.reader.ClipDataset`, decoded straight at
    `image_hw` (height, width px) when given (the model's resolution: no resize per step);
    `preload` decodes every frame once into memory (see ClipDataset); `cameras`: the camera
    columns, in order (all of the dataset's when empty). Batch it with `clip_loader`."""
    size = None if image_hw is None else (image_hw[1], image_hw[0])
    return _reader().ClipDataset(data, split=split, frames=n_frames, size=size,
                                 preload=preload, cameras=tuple(cameras) or None)


def with_split(data: Sequence[Path], split: str) -> list[Path]:
    """The dataset folders of `data` whose manifest has shards of `split`, in order; a split
    that no folder has raises naming the folders (a small folder, a DAgger round of a few
    scenarios, may lack one)."""
    def has(d: Path) -> bool:
        manifest = json.loads((Path(d) / "meta" / "manifest.json").read_text())
        return any(s["split"] == split for s in manifest["shards"])

    found = [Path(d) for d in data if has(d)]
    if not found:
        raise ValueError(f"no dataset of {[str(d) for d in data]} has a {split!r} split")
    return found


def open_clips(data: Sequence[Path], split: str, cfg: AgentConfig, preload: bool = False
               ) -> list[Dataset]:
    """`open_split` of each dataset folder in `data` that has the split, as the model of `cfg`
    takes them: its frames, resolution and views (the cameras must match: `dataset_info`).
    A small folder (a DAgger round of a few scenarios) may lack a split; one that no folder
    has raises naming the folders."""
    return [open_split(d, split, cfg.n_frames, cfg.image_hw, preload, cfg.views)
            for d in with_split(data, split)]


def join_clips(clips: Sequence[Dataset], only_ok: bool = False) -> Dataset:
    """One dataset of the clips of several ClipDatasets; with `only_ok` without the clips
    that repeat a frame at speed (agent.features.clip_ok). One unfiltered dataset is
    returned as it is (its fast batches kept)."""
    from agent.features import clip_ok

    if len(clips) == 1 and not only_ok:
        return clips[0]
    parts = [Subset(c, np.flatnonzero(clip_ok(c.labels, c.frames)).tolist()) if only_ok
             else c for c in clips]
    return ConcatDataset(parts)


def clip_loader(dataset: Dataset, **kwargs: Any) -> DataLoader:
    """A DataLoader (`kwargs` as torch's) over `dataset` collating with ClipDataset.collate:
    ClipDataset batches are decoded straight into their batch tensor and arrive from the
    workers without a copy; any other dataset of item dicts is collated as by default.
    Worker processes persist across epochs unless `persistent_workers=False` is given (they
    keep their open shards and shared-memory slots; a restart per epoch costs about a second
    of imports and shard opening per worker)."""
    if kwargs.get("num_workers", 0) > 0:
        kwargs.setdefault("persistent_workers", True)
    collate = getattr(dataset, "collate", _reader().ClipDataset.collate)
    return DataLoader(dataset, collate_fn=collate, **kwargs)


DATASET_INFO = "dataset.json"


def dataset_info(data: Sequence[Path]) -> dict:
    """What inference must match of the training data: the cameras' calibration and size and
    the JPEG quality, the same in every folder of `data` (else a ValueError naming the
    folders and the field), and the folders."""
    out: dict = {}
    for d in data:
        info = json.loads((Path(d) / "meta/info.json").read_text())
        this = {"cameras": info["cameras"], "jpeg_quality": info["jpeg_quality"]}
        for k, v in this.items():
            if k in out and out[k] != v:
                raise ValueError(f"{d}: its {k} differ from those of {data[0]}; a model "
                                 f"trains on datasets recorded with one rig and quality")
        out |= this
    return out | {"data": [str(d) for d in data]}


def write_dataset_info(data: Sequence[Path], run: Path) -> None:
    """Keep `dataset_info(data)` in the run folder (read back by agent.driver)."""
    run.mkdir(parents=True, exist_ok=True)
    (run / DATASET_INFO).write_text(json.dumps(dataset_info(data), indent=1))
