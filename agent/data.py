"""Where the agent's command-line tools get their samples: the dataset reader's clips."""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType
from typing import Any

from torch.utils.data import DataLoader, Dataset


def _reader() -> ModuleType:
    try:
        from dataset import reader
    except ImportError as e:
        raise SystemExit(f"the dataset reader (dataset/reader.py) is not available: {e}") from e
    return reader


def open_split(data: Path, split: str, n_frames: int,
               image_hw: tuple[int, int] | None = None, preload: bool = False) -> Dataset:
    """The clips (batch contract of agent.model.MODEL_INPUTS and the label fields) of one split
    of the dataset folder `data`, read by `dataset.reader.ClipDataset`, decoded straight at
    `image_hw` (height, width px) when given (the model's resolution: no resize per step);
    `preload` decodes every frame once into memory (see ClipDataset). Batch it with
    `clip_loader`."""
    size = None if image_hw is None else (image_hw[1], image_hw[0])
    return _reader().ClipDataset(data, split=split, frames=n_frames, size=size,
                                 preload=preload)


def clip_loader(dataset: Dataset, **kwargs: Any) -> DataLoader:
    """A DataLoader (`kwargs` as torch's) over `dataset` collating with ClipDataset.collate:
    ClipDataset batches are decoded straight into their batch tensor and arrive from the
    workers without a copy; any other dataset of item dicts is collated as by default.
    Worker processes persist across epochs unless `persistent_workers=False` is given (they
    keep their open shards and shared-memory slots; a restart per epoch costs about a second
    of imports and shard opening per worker)."""
    if kwargs.get("num_workers", 0) > 0:
        kwargs.setdefault("persistent_workers", True)
    return DataLoader(dataset, collate_fn=_reader().ClipDataset.collate, **kwargs)


DATASET_INFO = "dataset.json"


def write_dataset_info(data: Path, run: Path) -> None:
    """Keep what inference must match of the training data in the run folder: the cameras'
    calibration and size and the JPEG quality (read back by agent.driver)."""
    info = json.loads((Path(data) / "meta/info.json").read_text())
    run.mkdir(parents=True, exist_ok=True)
    (run / DATASET_INFO).write_text(json.dumps(
        {"cameras": info["cameras"], "jpeg_quality": info["jpeg_quality"], "data": str(data)},
        indent=1))
