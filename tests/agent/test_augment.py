import numpy as np
import pytest
import torch

from agent.augment import StaticVideoAugment, static_video
from expert.cot import FinalDecision
from tests.agent.helpers import SyntheticDataset, synthetic_item


def _item(**labels):
    return synthetic_item(np.random.default_rng(1), **labels)


def test_static_video_repeats_the_current_frame_and_clears_the_collision():
    item = _item(collision_hazard=1, collision_actor=2, light_hazard=0, stop_sign_hazard=0,
                 ahead_exists=0, junction=0, junction_distance_m=float("inf"))
    assert item["final_decision"] == FinalDecision.BRAKE
    out = static_video(item)
    for t in range(3):
        assert torch.equal(out["images"][:, t], item["images"][:, -1])
    assert out["collision_hazard"] == 0 and out["collision_actor"] == 0
    assert out["final_decision"] == FinalDecision.SPEED_LIMIT
    assert out["target_speed_kmh"] == item["speed_limit_kmh"]
    assert item["collision_hazard"] == 1  # the original is untouched
    assert not torch.equal(item["images"][:, 0], item["images"][:, -1])


def test_static_video_still_brakes_for_another_hazard():
    out = static_video(_item(collision_hazard=1, light_hazard=1))
    assert out["collision_hazard"] == 0 and out["final_decision"] == FinalDecision.BRAKE


def test_augmented_dataset_appends_one_copy_per_positive():
    base = SyntheticDataset(12, seed=5)
    positives = [i for i in range(12) if base[i]["collision_hazard"]]
    assert 0 < len(positives) < 12
    aug = StaticVideoAugment(base)
    assert aug.positives == positives and len(aug) == 12 + len(positives)
    assert aug[0] is base[0]
    copy = aug[12]
    assert copy["collision_hazard"] == 0
    assert torch.equal(copy["images"][:, 0], base[positives[0]]["images"][:, -1])
    assert len(StaticVideoAugment(base, positives=positives[:1])) == 13
    with pytest.raises(IndexError):
        aug[len(aug)]
