"""The actor table: one structure-of-arrays view of every actor in the world at one step.

Each behaviour system (ego, traffic, walkers, scripted actors) keeps its own contiguous arrays
and the world concatenates them into an `ActorTable` for sensors, collisions, criteria and the
expert. Ids are unique over an episode and never reused; the ego is id 0.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np


class IdSource:
    """Hands out fresh actor ids (int64), starting at 1 (0 is the ego)."""

    def __init__(self) -> None:
        self.next = 1

    def take(self, n: int) -> np.ndarray:
        out = np.arange(self.next, self.next + n, dtype=np.int64)
        self.next += n
        return out


@dataclass(frozen=True)
class ActorTable:
    """All actors at one step. N rows.

    id (N,) int64; kind (N,) ActorKind; controller (N,) Controller; xy (N, 2) m; heading (N,) rad;
    speed (N,) m/s; length / width / height (N,) m; lane (N,) lane id or -1; s (N,) m along it;
    role (N,) int: 0 background, 1 scenario actor, 2 emergency vehicle, 3 truck.
    """

    id: np.ndarray
    kind: np.ndarray
    controller: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    lane: np.ndarray
    s: np.ndarray
    role: np.ndarray

    def __len__(self) -> int:
        return len(self.id)

    @staticmethod
    def concat(parts: list[ActorTable]) -> ActorTable:
        names = ActorTable.__dataclass_fields__
        return ActorTable(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names})

    def digest(self) -> str:
        """SHA-256 over every column's bytes: equal digests mean identical worlds."""
        h = hashlib.sha256()
        for k in ActorTable.__dataclass_fields__:
            h.update(np.ascontiguousarray(getattr(self, k)).tobytes())
        return h.hexdigest()

    def row(self, actor_id: int) -> int:
        """Row index of `actor_id` (ValueError if absent)."""
        idx = np.flatnonzero(self.id == actor_id)
        if len(idx) == 0:
            raise ValueError(f"no actor with id {actor_id}")
        return int(idx[0])
