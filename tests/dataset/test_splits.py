"""Balanced splits by scenario."""

from __future__ import annotations

import numpy as np

from dataset.splits import assign_splits, split_report


def _scenarios(n: int, seed: int):
    rng = np.random.default_rng(seed)
    counts, sizes = {}, {}
    for i in range(n):
        size = int(rng.integers(5, 40))
        brake = int(rng.binomial(size, rng.choice([0.05, 0.6])))
        counts[f"s{i:03d}"] = {"final_decision": {0: size - brake, 5: brake},
                               "junction": {0: size // 2, 1: size - size // 2}}
        sizes[f"s{i:03d}"] = size
    return counts, sizes


def test_shares_and_balance_beat_a_random_assignment():
    counts, sizes = _scenarios(200, 0)
    splits = assign_splits(counts, sizes, seed=0)
    rep = split_report(counts, sizes, splits)
    shares = {k: v["share"] for k, v in rep["splits"].items()}
    assert abs(shares["train"] - 0.70) < 0.02 and abs(shares["val"] - 0.15) < 0.02
    rng = np.random.default_rng(1)
    ids = sorted(sizes)
    rand = dict(zip(ids, rng.choice(["train", "val", "test"], len(ids), p=[0.7, 0.15, 0.15]),
                    strict=True))
    worst = rep["largest_difference"]["difference"]
    assert worst < 0.02 < split_report(counts, sizes, rand)["largest_difference"]["difference"]


def test_deterministic_and_seeded():
    counts, sizes = _scenarios(60, 3)
    assert assign_splits(counts, sizes, 0) == assign_splits(counts, sizes, 0)
    assert set(assign_splits(counts, sizes, 0).values()) == {"train", "val", "test"}


def test_empty_scenarios_spread_by_share():
    sizes = {f"e{i}": 0 for i in range(20)}
    splits = assign_splits({k: {} for k in sizes}, sizes)
    n = {s: sum(v == s for v in splits.values()) for s in ("train", "val", "test")}
    assert n == {"train": 14, "val": 3, "test": 3}


def test_a_class_a_split_cannot_hold_is_reported_missing():
    counts = {"a": {"light_hazard": {0: 10, 1: 4}}, "b": {"light_hazard": {0: 10}},
              "c": {"light_hazard": {0: 9}}}
    sizes = {"a": 14, "b": 10, "c": 9}
    splits = {"a": "train", "b": "val", "c": "test"}
    rep = split_report(counts, sizes, splits)
    assert rep["missing"] == [{"split": "val", "field": "light_hazard", "class": 1},
                              {"split": "test", "field": "light_hazard", "class": 1}]
    counts, sizes = _scenarios(200, 0)
    assert split_report(counts, sizes, assign_splits(counts, sizes, seed=0))["missing"] == []
