"""Splits by scenario (70 / 15 / 15) that keep the CoT class frequencies alike.

Each scenario is a vector of counts: its samples, and its samples per class of every CoT
classification field. `assign_splits` places scenarios one at a time, largest first (ties in a
seeded order), into the split that leaves the sum over splits of |counts_s - share_s * total|
(L1, every count normalised by the dataset's total of that count) smallest: sizes and label
distributions are matched together. `split_report` measures the result: the largest
difference, over every class of every field, between the class frequencies of two splits.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

SHARES: dict[str, float] = {"train": 0.70, "val": 0.15, "test": 0.15}

Counts = Mapping[str, Mapping[int, int]]


def _keys(counts: Mapping[str, Counts]) -> list[tuple[str, int]]:
    return sorted({(f, int(c)) for cc in counts.values() for f, d in cc.items() for c in d})


def _matrix(ids: list[str], counts: Mapping[str, Counts], sizes: Mapping[str, int]
            ) -> np.ndarray:
    keys = _keys(counts)
    m = np.zeros((len(ids), len(keys) + 1))
    for i, sid in enumerate(ids):
        m[i, 0] = sizes[sid]
        for j, (f, c) in enumerate(keys, start=1):
            m[i, j] = counts[sid].get(f, {}).get(c, 0)
    return m


def assign_splits(counts: Mapping[str, Counts], sizes: Mapping[str, int], seed: int = 0,
                  shares: Mapping[str, float] = SHARES) -> dict[str, str]:
    """scenario id -> split name. counts: scenario id -> field -> class -> samples; sizes:
    scenario id -> samples. Deterministic in (counts, sizes, seed); scenarios with no samples
    go round-robin so every split still gets its share of scenarios."""
    names = list(shares)
    share = np.array([shares[n] for n in names])
    ids = sorted(sizes)
    m = _matrix(ids, counts, sizes)
    total = m.sum(axis=0)
    scale = np.where(total > 0, 1.0 / np.maximum(total, 1e-12), 0.0)
    order = np.random.default_rng(seed).permutation(len(ids))
    order = order[np.argsort(-m[order, 0], kind="stable")]
    acc = np.zeros((len(names), m.shape[1]))
    empties = np.zeros(len(names))  # scenarios without samples per split
    out: dict[str, str] = {}
    for i in order:
        if m[i, 0] == 0:
            best = int(np.argmax(share * (empties.sum() + 1) - empties))
            empties[best] += 1
        else:
            costs = [float(np.abs((acc + np.eye(len(names))[s][:, None] * m[i]
                                   - share[:, None] * total) * scale).sum())
                     for s in range(len(names))]
            best = int(np.argmin(costs))
            acc[best] += m[i]
        out[ids[i]] = names[best]
    return out


def split_report(counts: Mapping[str, Counts], sizes: Mapping[str, int],
                 splits: Mapping[str, str]) -> dict:
    """Per split: scenarios, samples and their share; class frequencies per field; the
    largest frequency difference between two splits ({"field", "class", "difference"}); and
    "missing": each class the dataset has that a split holds no sample of ({"split", "field",
    "class"}: too few scenarios to balance)."""
    names = sorted(set(splits.values()), key=lambda n: list(SHARES).index(n)
                   if n in SHARES else len(SHARES))
    keys = _keys(counts)
    per: dict[str, dict] = {}
    total = sum(sizes.values()) or 1
    freq: dict[str, dict[tuple[str, int], float]] = {}
    for n in names:
        members = [s for s, v in splits.items() if v == n]
        rows = sum(sizes[s] for s in members)
        per[n] = {"scenarios": len(members), "samples": rows, "share": rows / total}
        freq[n] = {}
        for f, c in keys:
            k = sum(counts[s].get(f, {}).get(c, 0) for s in members)
            freq[n][(f, c)] = k / rows if rows else 0.0
        per[n]["frequencies"] = {f: {str(c): round(freq[n][(f, c)], 4) for ff, c in keys
                                     if ff == f} for f in dict.fromkeys(f for f, _ in keys)}
    worst = {"field": None, "class": None, "difference": 0.0}
    for f, c in keys:
        vals = [freq[n][(f, c)] for n in names if per[n]["samples"]]
        if len(vals) > 1 and max(vals) - min(vals) > worst["difference"]:
            worst = {"field": f, "class": c, "difference": round(max(vals) - min(vals), 4)}
    missing = [{"split": n, "field": f, "class": c} for n in names if per[n]["samples"]
               for f, c in keys if freq[n][(f, c)] == 0.0]
    return {"splits": per, "largest_difference": worst, "missing": missing}


__all__ = ["SHARES", "assign_splits", "split_report"]
