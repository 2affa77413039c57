"""The expert in shadow: any driver drives while the rule-based expert steps every tick on the
same world, keeping its own state (ahead hysteresis, stop signs cleared, streaks, PIDs), so
that what the expert would do is known on every state the driver visits.

Two uses:
- On-policy labels (DAgger): `ShadowExpert(driver, beta=B, label="expert")` is the driver a
  dataset job records with; `last_cot` is the expert's CoT, the label of the state the learner
  reached. With probability `beta` per segment (a duration drawn uniformly from `segment_s`)
  the expert's control is applied instead of the driver's (`expert_drove`).
- Diagnostics: `HeadAgreement` counts, per binary CoT head, the driver's predictions against
  the expert's at rest and moving (`ShadowExpert(driver, agreement=HeadAgreement())`,
  `label="driver"` keeps the driver's CoT as `last_cot` for run logs and videos).

Nothing here imports the route runner: it drives through the same small Driver protocol.
"""

from __future__ import annotations

import numpy as np

from expert.cot import CoT, FinalDecision
from expert.policy import Expert
from sim.map import Map
from sim.route import Route

HEADS = ("light_hazard", "stop_sign_hazard", "collision_hazard", "junction", "ahead_exists",
         "brake")
"""The binary CoT aspects compared; "brake" is final_decision == BRAKE."""
REST_MPS = 0.1  # below this the ego is at rest (the expert's full stop)


def _flag(cot: CoT, head: str) -> bool:
    if head == "brake":
        return cot.final_decision == FinalDecision.BRAKE
    return bool(getattr(cot, head))


class HeadAgreement:
    """Counts (tp, fp, fn, tn) per head of `HEADS` and state ("rest", "moving") of a driver's
    CoT against the expert's (the truth)."""

    def __init__(self) -> None:
        self.counts = {h: {s: [0, 0, 0, 0] for s in ("rest", "moving")} for h in HEADS}

    def update(self, pred: CoT, truth: CoT, speed_mps: float) -> None:
        state = "rest" if speed_mps < REST_MPS else "moving"
        for h in HEADS:
            p, t = _flag(pred, h), _flag(truth, h)
            self.counts[h][state][int(not t) + 2 * int(not p)] += 1  # tp, fp, fn, tn

    def to_dict(self) -> dict:
        """head -> state -> {"tp", "fp", "fn", "tn", "precision", "recall"} (None where
        undefined), states "rest", "moving" and "all"."""
        return table({h: {s: list(c) for s, c in v.items()} for h, v in self.counts.items()})


def table(counts: dict[str, dict[str, list[int]]]) -> dict:
    """`HeadAgreement.to_dict` of raw counts head -> state -> [tp, fp, fn, tn] (summed over
    routes by `merge`)."""
    out: dict = {}
    for h, states in counts.items():
        rows = dict(states)
        rows["all"] = [sum(c[i] for c in states.values()) for i in range(4)]
        out[h] = {}
        for s, (tp, fp, fn, tn) in rows.items():
            out[h][s] = {"tp": tp, "fp": fp, "fn": fn, "tn": tn,
                         "precision": round(tp / (tp + fp), 4) if tp + fp else None,
                         "recall": round(tp / (tp + fn), 4) if tp + fn else None}
    return out


def merge(tables: list[dict]) -> dict:
    """The `to_dict` of the summed counts of several `to_dict` results."""
    counts: dict[str, dict[str, list[int]]] = {}
    for t in tables:
        for h, states in t.items():
            for s, v in states.items():
                if s == "all":
                    continue
                c = counts.setdefault(h, {}).setdefault(s, [0, 0, 0, 0])
                for i, k in enumerate(("tp", "fp", "fn", "tn")):
                    c[i] += v[k]
    return table(counts)


class ShadowExpert:
    """A driver (module docstring): `driver` drives, the expert steps in shadow every tick.

    beta: probability that a segment is driven by the expert; segment_s: (min, max) s of a
    segment; seed: the segment draws; label: "expert" (last_cot is the expert's CoT) or
    "driver" (the driver's); agreement: counts the driver's CoT against the expert's on every
    tick the driver has one."""

    def __init__(self, driver, beta: float = 0.0, segment_s: tuple[float, float] = (2.0, 4.0),
                 seed: int = 0, label: str = "expert", agreement: HeadAgreement | None = None):
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"ShadowExpert: beta {beta!r} must be in [0, 1]")
        if label not in ("expert", "driver"):
            raise ValueError(f"ShadowExpert: label {label!r} must be 'expert' or 'driver'")
        if not 0 < segment_s[0] <= segment_s[1]:
            raise ValueError(f"ShadowExpert: segment_s {segment_s!r} must be 0 < min <= max")
        self.driver, self.beta, self.segment_s = driver, float(beta), segment_s
        self.seed, self.label, self.agreement = seed, label, agreement
        self.name = f"shadow({getattr(driver, 'name', type(driver).__name__)})"
        self.expert: Expert | None = None
        self.expert_cot: CoT | None = None
        self.driver_cot: CoT | None = None
        self.expert_drove = False

    def reset(self, world_map: Map, route: Route) -> None:
        self.driver.reset(world_map, route)
        self.expert = Expert(world_map, route)
        self.rng = np.random.default_rng(self.seed)
        self.segment_left = 0
        self.expert_drove = False
        self.expert_cot = self.driver_cot = None

    @property
    def last_cot(self) -> CoT | None:
        return self.expert_cot if self.label == "expert" else self.driver_cot

    def step(self, world) -> tuple[float, float, float]:
        if self.expert is None:
            raise RuntimeError("ShadowExpert.step before reset")
        expert_control, self.expert_cot = self.expert.step(world)
        control = self.driver.step(world)
        self.driver_cot = getattr(self.driver, "last_cot", None)
        if self.agreement is not None and self.driver_cot is not None:
            self.agreement.update(self.driver_cot, self.expert_cot, world.ego.speed)
        if self.segment_left <= 0:
            lo, hi = self.segment_s
            self.segment_left = max(round(self.rng.uniform(lo, hi) / world.dt), 1)
            self.expert_drove = bool(self.rng.random() < self.beta)
        self.segment_left -= 1
        return tuple(expert_control) if self.expert_drove else control


__all__ = ["HEADS", "HeadAgreement", "ShadowExpert", "merge", "table"]
