"""Batches that leave a DataLoader worker without a copy: the worker decodes a batch into a
`Slot` (a shared-memory buffer of its `SlotPool`) and sends it as a `SharedBatch`, which
unpickles in the consumer to a plain dict of tensors whose images are the slot's memory; the
slot goes back to the worker's pool once the consumer has dropped every tensor using it
(shared memory is reused rather than allocated per batch: fresh pages cost more to fault in
than the batch costs to decode). `ClipBatch` is what `ClipDataset.__getitems__` returns.
"""

from __future__ import annotations

import os
import time
import weakref
from collections.abc import Sequence
from functools import cached_property

import numpy as np
import torch

HEADER = 64  # bytes before a slot's images; byte 0 is 1 while the slot is lent out
POOL_SLOTS = 8  # free slots a worker keeps for reuse
POOL_IN_FLIGHT = 2  # slots out (queued or with the consumer) before a worker waits for one
# to come back rather than make another: torch's default prefetch_factor, so that a worker
# decodes its next batch while its last ones wait their turn in the DataLoader (delivered in
# order, a worker's batch waits for the other workers' earlier ones)
POOL_WAIT_S, POOL_POLL_S = 0.25, 0.0005  # s a worker waits for a slot to come back, poll step


class Slot:
    """One DataLoader worker's shared-memory buffer for the images of a batch, reused for
    later batches: lent out by `lend` until both the worker's views of it are gone and,
    once the batch was sent (`SharedBatch`), the receiving process has released it (it
    clears header byte 0 through its own mapping)."""

    def __init__(self, nbytes: int):  # shared memory as torch's default_collate allocates it
        self.storage = torch.UntypedStorage._new_shared(HEADER + nbytes)
        self.array = torch.empty(0, dtype=torch.uint8).set_(self.storage).numpy()
        self.nbytes = nbytes
        self.lease: weakref.ref | None = None
        self.sent = False

    def free(self) -> bool:
        return self.array[0] == 0 and (self.lease is None or self.lease() is None)

    def lend(self, shape: tuple[int, ...]) -> torch.Tensor:
        """A uint8 tensor of `shape` in this slot; every view of it keeps the slot lent."""
        self.array[0], self.sent = 1, False
        lease = self.array[HEADER:HEADER + int(np.prod(shape))].reshape(shape)
        self.lease = weakref.ref(lease)
        weakref.finalize(lease, self._dropped)
        return torch.from_numpy(lease)

    def _dropped(self) -> None:
        if not self.sent:
            self.array[0] = 0


class SlotPool:
    """The slots of one process (a forked child starts an empty pool of its own)."""

    def __init__(self) -> None:
        self.slots: list[Slot] = []
        self.pid = os.getpid()
        self.patient = True

    def take(self, nbytes: int) -> Slot:
        """A free slot holding at least `nbytes` (the smallest such), else a new one. When
        none is free but POOL_IN_FLIGHT slots that fit are out (queued or with the consumer),
        first waits up to POOL_WAIT_S for one: a consumer that drops each batch at once gives
        it back within milliseconds, far sooner than fresh shared memory faults in; after a
        wait in vain (a consumer that keeps batches) the pool just grows. Free slots beyond
        POOL_SLOTS are dropped."""
        if self.pid != os.getpid():
            self.slots, self.pid, self.patient = [], os.getpid(), True
        deadline = time.monotonic() + POOL_WAIT_S
        while True:
            free = [s for s in self.slots if s.free()]
            fits = [s for s in free if s.nbytes >= nbytes]
            out = [s for s in self.slots if s.nbytes >= nbytes and s not in free]
            if fits or len(out) < POOL_IN_FLIGHT or not self.patient:
                break
            if time.monotonic() > deadline:
                self.patient = False
                break
            time.sleep(POOL_POLL_S)
        slot = min(fits, key=lambda s: s.nbytes) if fits else Slot(nbytes)
        if not fits:
            self.slots.append(slot)
        for spare in [s for s in free if s is not slot][POOL_SLOTS:]:
            self.slots.remove(spare)
        return slot


def _release(header: np.ndarray) -> None:
    header[0] = 0


def _receive(storage: torch.UntypedStorage, shape: tuple[int, ...],
             labels: dict[str, np.ndarray], lidar: list[np.ndarray] | None
             ) -> dict[str, torch.Tensor | list[torch.Tensor]]:
    """The batch a `SharedBatch` pickles to, in the receiving process: its images are the
    slot's memory, given back to the worker when the last tensor using them is gone."""
    whole = torch.empty(0, dtype=torch.uint8).set_(storage).numpy()
    images = whole[HEADER:HEADER + int(np.prod(shape))].reshape(shape)
    weakref.finalize(images, _release, whole[:1]).atexit = False
    return _batch_dict(torch.from_numpy(images), labels, lidar)


def _batch_dict(images: torch.Tensor, labels: dict[str, np.ndarray],
                lidar: list[np.ndarray] | None) -> dict[str, torch.Tensor | list[torch.Tensor]]:
    """The batch of ClipDataset's module docstring: labels, then images, then lidar."""
    batch: dict[str, torch.Tensor | list[torch.Tensor]] = {
        n: torch.from_numpy(a) for n, a in labels.items()}
    batch["images"] = images
    if lidar is not None:
        batch["lidar"] = [torch.from_numpy(p) for p in lidar]
    return batch


class SharedBatch:
    """A collated batch in a worker whose images are in a `Slot`: pickles (once) to the
    plain batch dict of `_receive`, sending the slot's memory rather than a copy."""

    def __init__(self, slot: Slot, images: torch.Tensor, labels: dict[str, np.ndarray],
                 lidar: list[np.ndarray] | None):
        self.slot, self.images, self.labels, self.lidar = slot, images, labels, lidar

    def __reduce__(self) -> tuple:
        if self.slot.sent:
            raise RuntimeError("a batch in a worker's shared memory is sent once")
        self.slot.sent = True
        return _receive, (self.slot.storage, tuple(self.images.shape), self.labels, self.lidar)


class ClipBatch(Sequence):
    """What `ClipDataset.__getitems__` returns: the B items of a batch (a sequence of item
    dicts, as any collate expects; images are views of one tensor) that also holds them
    collated (`collated`), which `ClipDataset.collate` passes on without a copy.

    images: uint8 (B, V, T, 3, H, W); labels: name -> (B, ...) array; lidar: B (N, 4) arrays
    or None."""

    def __init__(self, images: torch.Tensor, labels: dict[str, np.ndarray],
                 lidar: list[np.ndarray] | None, slot: Slot | None = None):
        self.images, self.labels, self.lidar, self.slot = images, labels, lidar, slot

    @property
    def collated(self) -> dict[str, torch.Tensor | list[torch.Tensor]] | SharedBatch:
        """The batch dict, or in a worker the `SharedBatch` that pickles to it."""
        if self.slot is not None:
            return SharedBatch(self.slot, self.images, self.labels, self.lidar)
        return _batch_dict(self.images, self.labels, self.lidar)

    @cached_property
    def _items(self) -> list[dict[str, torch.Tensor]]:
        items = []
        for k in range(len(self.images)):
            item = {n: torch.tensor(a[k]) for n, a in self.labels.items()}
            item["images"] = self.images[k]
            if self.lidar is not None:
                item["lidar"] = torch.from_numpy(self.lidar[k])
            items.append(item)
        return items

    def __len__(self) -> int:
        return len(self.images)

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:  # type: ignore[override]
        return self._items[k]


__all__ = ["ClipBatch", "SharedBatch", "Slot", "SlotPool"]
