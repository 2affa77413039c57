"""Where the agent's command-line tools get their samples: the dataset reader's clips."""

from __future__ import annotations

import json
from pathlib import Path

from torch.utils.data import Dataset


def open_split(data: Path, split: str, n_frames: int,
               image_hw: tuple[int, int] | None = None, preload: bool = False) -> Dataset:
    """The clips (batch contract of agent.model.MODEL_INPUTS and the label fields) of one split
    of the dataset folder `data`, read by `dataset.reader.ClipDataset`, decoded straight at
    `image_hw` (height, width px) when given (the model's resolution: no resize per step);
    `preload` decodes every frame once into memory (see ClipDataset)."""
    try:
        from dataset.reader import ClipDataset
    except ImportError as e:
        raise SystemExit(f"the dataset reader (dataset/reader.py) is not available: {e}") from e
    size = None if image_hw is None else (image_hw[1], image_hw[0])
    return ClipDataset(data, split=split, frames=n_frames, size=size, preload=preload)


DATASET_INFO = "dataset.json"


def write_dataset_info(data: Path, run: Path) -> None:
    """Keep what inference must match of the training data in the run folder: the cameras'
    calibration and size and the JPEG quality (read back by agent.driver)."""
    info = json.loads((Path(data) / "meta/info.json").read_text())
    run.mkdir(parents=True, exist_ok=True)
    (run / DATASET_INFO).write_text(json.dumps(
        {"cameras": info["cameras"], "jpeg_quality": info["jpeg_quality"], "data": str(data)},
        indent=1))
