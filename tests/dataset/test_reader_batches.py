"""ClipDataset's batched fetch: `__getitems__` + `ClipDataset.collate` give the same batches as
items stacked by torch's default collate, with DataLoader workers too, deterministically, and
a worker reuses a batch's shared memory only once the consumer has dropped it."""

from __future__ import annotations

import functools
import os
import pickle
import time
from multiprocessing.reduction import ForkingPickler
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader, default_collate

import dataset.shm_batch as shm
from dataset.reader import LABELS, ClipBatch, ClipDataset


def _assert_batches_equal(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        if isinstance(a[k], list):
            assert len(a[k]) == len(b[k]) and all(map(torch.equal, a[k], b[k])), k
        else:
            assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), k


def _stacked(ds: ClipDataset, indices: list[int]) -> dict:
    items = [ds[i] for i in indices]
    lidar = [it.pop("lidar") for it in items] if ds.lidar else None
    batch = default_collate(items)
    if lidar is not None:
        batch["lidar"] = lidar
    return batch


@pytest.mark.parametrize("lidar", [False, True])
def test_batched_fetch_equals_the_items(tiny, lidar):
    out, _ = tiny
    ds = ClipDataset(out, "train", size=(32, 16), lidar=lidar)
    indices = [len(ds) - 1, 0, 3, -2, 3]
    batch = ClipDataset.collate(ds.__getitems__(indices))
    assert list(batch)[:len(LABELS)] == list(LABELS) and batch["images"].shape == (
        5, 2, 3, 3, 16, 32)
    _assert_batches_equal(batch, _stacked(ds, indices))
    fetched = ds.__getitems__(indices)
    assert isinstance(fetched, ClipBatch) and len(fetched) == 5
    for item, i in zip(fetched, indices, strict=True):  # any collate sees plain items
        _assert_batches_equal(item, ds[i])
    with pytest.raises(IndexError, match="out of range"):
        ds.__getitems__([0, len(ds)])


def test_collate_falls_back_to_the_default_for_plain_items(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train", size=(32, 16))
    _assert_batches_equal(ClipDataset.collate([ds[1], ds[2]]), _stacked(ds, [1, 2]))


def _epochs(ds: ClipDataset, collate, seed: int, epochs: int = 2) -> list[dict]:
    dl = DataLoader(ds, batch_size=3, shuffle=True, num_workers=2, collate_fn=collate,
                    generator=torch.Generator().manual_seed(seed), persistent_workers=True)
    return [batch for _ in range(epochs) for batch in dl]


def test_workers_deliver_every_row_once_and_deterministically(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train", size=(32, 16))
    fast = _epochs(ds, ClipDataset.collate, seed=3)
    assert len(fast) == 2 * -(-len(ds) // 3)
    seen = torch.cat([b["index"] for b in fast]).tolist()
    assert sorted(seen) == sorted(2 * ds.labels["index"].tolist())
    again, default = _epochs(ds, ClipDataset.collate, seed=3), _epochs(ds, None, seed=3)
    for a, b, c in zip(fast, again, default, strict=True):
        _assert_batches_equal(a, b)
        _assert_batches_equal(a, c)
    for b in fast:  # every batch kept still holds its own clips (no slot was reused under it)
        _assert_batches_equal(b, _stacked(ds, b["index"].tolist()))


def _note_start(folder: str, worker: int) -> None:
    (Path(folder) / f"{os.getpid()}-{worker}").touch()


@pytest.mark.parametrize("persistent", [None, False])
def test_clip_loader_keeps_its_workers_across_epochs_unless_told_not_to(tiny, tmp_path,
                                                                        persistent):
    from agent.data import clip_loader

    out, _ = tiny
    ds = ClipDataset(out, "train", size=(32, 16))
    kwargs = {} if persistent is None else {"persistent_workers": persistent}
    dl = clip_loader(ds, batch_size=3, num_workers=2, **kwargs,
                     worker_init_fn=functools.partial(_note_start, str(tmp_path)))
    assert dl.collate_fn is ClipDataset.collate
    epochs = [torch.cat([b["index"] for b in dl]).tolist() for _ in range(3)]
    assert epochs[0] == epochs[1] == epochs[2] == ds.labels["index"].tolist()
    assert len(list(tmp_path.iterdir())) == (2 if persistent is None else 6)
    assert not clip_loader(ds, batch_size=3).persistent_workers  # no workers: no option


def test_kept_batches_stay_intact_while_dropped_ones_are_reused(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train", size=(32, 16))
    dl = DataLoader(ds, batch_size=2, shuffle=True, num_workers=2,
                    collate_fn=ClipDataset.collate, generator=torch.Generator().manual_seed(1))
    kept, views = [], []
    for _ in range(3):
        for k, batch in enumerate(dl):
            if k % 3 == 0:
                kept.append(batch)
            elif k % 3 == 1:  # a view alone keeps the memory the consumer's
                views.append((batch["index"].tolist(), batch["images"][1:]))
    for b in kept:
        _assert_batches_equal(b, _stacked(ds, b["index"].tolist()))
    for idx, images in views:
        assert torch.equal(images, _stacked(ds, idx)["images"][1:])


def test_a_slot_comes_back_only_when_the_consumer_drops_the_batch(monkeypatch):
    monkeypatch.setattr(shm, "POOL_WAIT_S", 0.0)
    pool = shm.SlotPool()
    slot = pool.take(24)
    images = slot.lend((2, 3, 4))
    images.copy_(torch.arange(24, dtype=torch.uint8).reshape(2, 3, 4))
    labels = {"index": np.array([4, 7])}
    sent = ForkingPickler.dumps(ClipBatch(images, labels, None, slot).collated)
    del images
    assert pool.take(24) is not slot  # sent, not yet received
    received = pickle.loads(sent)
    assert received["index"].tolist() == [4, 7] and received["images"].sum().item() == 276
    view = received["images"][1]
    del received
    assert not slot.free()  # the view still uses it
    del view
    assert slot.free() and pool.take(24) is slot
    unsent = slot.lend((24,))
    assert not slot.free()
    del unsent  # dropped in the worker (e.g. copied by another collate): free again
    assert slot.free()


class _PoolSize(ClipDataset):
    """Reports the size of the fetching worker's slot pool as a label of each batch."""

    def __getitems__(self, indices):
        batch = super().__getitems__(indices)
        batch.labels["pool"] = np.full(len(indices), len(self._pool.slots))
        return batch


def test_a_worker_reuses_the_memory_of_batches_the_consumer_dropped(tiny, monkeypatch):
    monkeypatch.setattr(shm, "POOL_WAIT_S", 30.0)  # inherited by the forked workers
    out, _ = tiny
    ds = _PoolSize(out, "train", size=(32, 16))
    dl = DataLoader(ds, batch_size=2, num_workers=1, prefetch_factor=2,
                    collate_fn=ClipDataset.collate)
    it, sizes = iter(dl), []
    for _ in range(len(dl)):
        batch = next(it)
        sizes.append(int(batch["pool"].max()))
        del batch
    assert len(sizes) >= 4 and max(sizes) <= 2


def test_a_worker_makes_a_second_slot_while_its_first_batch_waits_its_turn(monkeypatch):
    """With one batch sent but not yet consumed (queued: the DataLoader delivers in order), a
    worker takes a new slot at once and decodes on; only with POOL_IN_FLIGHT slots out does
    it wait for one to come back (it used to wait with one out: two workers ran no faster
    than one)."""
    monkeypatch.setattr(shm, "POOL_WAIT_S", 5.0)
    pool = shm.SlotPool()
    sent = []
    for _ in range(shm.POOL_IN_FLIGHT):
        t0 = time.monotonic()
        slot = pool.take(24)
        assert time.monotonic() - t0 < 1.0 and all(slot is not s for s, _ in sent)
        images = slot.lend((2, 3, 4))
        sent.append((slot, ForkingPickler.dumps(
            ClipBatch(images, {"index": np.array([0, 1])}, None, slot).collated)))
        del images
    monkeypatch.setattr(shm, "POOL_WAIT_S", 0.2)
    t0 = time.monotonic()
    third = pool.take(24)  # POOL_IN_FLIGHT out: waits for one, in vain here, then grows
    assert time.monotonic() - t0 >= 0.2 and all(third is not s for s, _ in sent)
