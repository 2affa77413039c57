"""A tiny agent config and a synthetic dataset following the dataset reader's batch contract."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.utils.data import Dataset

from agent.config import AgentConfig, get_config
from agent.decision import make_cot

HW = (32, 64)


def tiny_config(**overrides) -> AgentConfig:
    """cpu-small shrunk to a model that overfits a batch in a few seconds on one core."""
    values = dict(image_hw=HW, d_model=32, pool_hw=(1, 2), enc_layers=1, dec_layers=1,
                  n_heads=2, ffn_dim=64, collision_queries=2, gru_hidden=16,
                  backbone_widths=(8, 8, 16, 16, 16), dropout=0.0)
    return get_config("cpu-small", **(values | overrides))


def synthetic_item(rng: np.random.Generator, hw: tuple[int, int] = HW, **labels) -> dict:
    """One dataset item with random images and random, consistent labels (`labels` override
    any field); final_decision and target_speed_kmh come from the expert's `decide`."""
    ahead = bool(labels.get("ahead_exists", rng.integers(2)))
    v = dict(
        light_hazard=int(rng.random() < 0.3), light_state=int(rng.integers(4)),
        stop_sign_hazard=int(rng.random() < 0.2), collision_hazard=int(rng.random() < 0.3),
        collision_actor=int(rng.integers(1, 4)), junction=int(rng.integers(2)),
        command=int(rng.choice([-1, 1, 2, 3, 4, 5, 6])), ahead_exists=int(ahead),
        ahead_decision=int(rng.integers(5)) if ahead else 0, path_class=int(rng.integers(3)),
        ego_speed_kmh=float(rng.uniform(0, 80)), speed_limit_kmh=50.0,
        ahead_distance_m=float(rng.uniform(3, 50)) if ahead else math.inf,
        ahead_speed_kmh=float(rng.uniform(0, 60)) if ahead else 0.0,
        junction_distance_m=float(rng.uniform(0, 80)) if rng.random() < 0.5 else math.inf,
        waypoints=np.cumsum(rng.normal([1.0, 0.0], [0.1, 0.2], (10, 2)), axis=0),
        target_point=np.array([30.0, rng.normal(0, 5)]),
    ) | labels
    if not v["collision_hazard"]:
        v["collision_actor"] = 0
    v["ahead_rel_speed_kmh"] = v["ahead_speed_kmh"] - v["ego_speed_kmh"] if ahead else 0.0
    v["ahead_ttc_s"] = math.inf
    v.setdefault("near_point", v["target_point"] * (5.0 / 30.0))
    v.setdefault("final_decision", 0)
    cot = make_cot(v)
    item = {k: torch.tensor(x, dtype=torch.float32 if isinstance(x, float | np.ndarray)
                            else torch.int64) for k, x in v.items()}
    item["final_decision"] = torch.tensor(int(cot.final_decision))
    item["target_speed_kmh"] = torch.tensor(cot.target_speed_kmh, dtype=torch.float32)
    item["images"] = torch.from_numpy(rng.integers(0, 256, (6, 3, 3, *hw), dtype=np.uint8))
    return item


class SyntheticDataset(Dataset):
    """n seeded synthetic items, generated once."""

    def __init__(self, n: int, seed: int = 0, hw: tuple[int, int] = HW):
        self.items = [synthetic_item(np.random.default_rng([seed, i]), hw) for i in range(n)]

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict:
        return self.items[i]
