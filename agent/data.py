"""Where the agent's command-line tools get their samples: the dataset reader's clips."""

from __future__ import annotations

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
