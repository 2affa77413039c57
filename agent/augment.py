"""The paper's fine-tuning augmentation: every collision-positive sample is copied with its
current frame repeated over the whole horizon (a static video, in which nothing moves) and
relabelled collision-free; its final decision and target speed are decided again from the
relabelled CoT (another hazard may still brake)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch.utils.data import Dataset

from agent.decision import make_cot


def static_video(item: dict[str, Any]) -> dict[str, Any]:
    """A copy of a dataset item whose images (V, T, 3, H, W) all show the current (last) frame,
    with collision_hazard and collision_actor none and the final decision re-decided."""
    out = dict(item)
    images = item["images"]
    out["images"] = images[:, -1:].expand_as(images).clone()
    out["collision_hazard"] = torch.zeros_like(item["collision_hazard"])
    out["collision_actor"] = torch.zeros_like(item["collision_actor"])
    cot = make_cot(out)
    out["final_decision"] = torch.full_like(item["final_decision"], int(cot.final_decision))
    out["target_speed_kmh"] = torch.full_like(item["target_speed_kmh"], cot.target_speed_kmh)
    return out


class StaticVideoAugment(Dataset):
    """`base`'s items followed by one static-video copy of each collision-positive item.

    positives: indices into `base` of the collision-positive items, when the caller knows them
    cheaply (e.g. from a label column); otherwise every item is read once to find them."""

    def __init__(self, base: Dataset, positives: Sequence[int] | None = None):
        self.base = base
        n = len(base)  # type: ignore[arg-type]
        self.positives = list(positives) if positives is not None else [
            i for i in range(n) if int(base[i]["collision_hazard"])]
        self.n_base = n

    def __len__(self) -> int:
        return self.n_base + len(self.positives)

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not 0 <= i < len(self):
            raise IndexError(i)
        if i < self.n_base:
            return self.base[i]
        return static_video(self.base[self.positives[i - self.n_base]])
