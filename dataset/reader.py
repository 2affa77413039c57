"""Reading a dataset: `ClipDataset`, a torch map-style Dataset of clips for a multi-worker
DataLoader; the shards are plain Parquet, so pyarrow, pandas or duckdb read them too.

A clip is the sample's current frame and the T-1 before it at 2 Hz, from the same scenario
(the earliest frames of a scenario repeat its first frame). At construction the label columns
of the split are read once (small); images are read per item, only the row groups holding the
clip's frames and only the camera columns, and decoded with OpenCV (at 1/2, 1/4 or 1/8 scale
straight from the JPEG down to the smallest such fraction not below `size`, then resized: far
cheaper than decoding at full size).

An item (`ds[i]`):
  "images" uint8 (V, T, 3, H, W) RGB, V cameras in `cameras` order, the current frame last;
  "lidar" float32 (N, 4) of the current frame when `lidar=True`;
  int64 scalars: every CoT classification field (flags as 0/1), "index", "episode_index",
  "frame_index"; float32 scalars: every CoT number (inf kept as inf), "timestamp";
  float32 "waypoints" (10, 2), "target_point" and "near_point" (2,) m in the ego frame.

A batch of B items: the same keys with a batch dim in front ("lidar": a list of B tensors).
For speed pass `collate_fn=ClipDataset.collate` to the DataLoader:

    DataLoader(ds, batch_size=8, shuffle=True, num_workers=2, collate_fn=ClipDataset.collate)

The DataLoader then fetches a batch with `ClipDataset.__getitems__`, which decodes its clips
straight into one (B, V, T, 3, H, W) tensor, and the collate passes that on without a copy. In
a worker the tensor lives in a shared-memory buffer the worker reuses once the consumer has
dropped every tensor that uses it (fresh shared memory costs more to fault in than decoding),
so a batch stays the consumer's own. The default collate still works, with a copy per batch.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
from torch.utils.data import Dataset, default_collate, get_worker_info

from dataset.schema import ENUMS, FLAGS, NUMBERS, POINTS, SCHEMA_VERSION
from dataset.shards import INFO, MANIFEST, sha256
from dataset.shm_batch import ClipBatch, SharedBatch, SlotPool

LABELS: tuple[str, ...] = ("index", "episode_index", "frame_index", "timestamp", *FLAGS,
                           *ENUMS, *NUMBERS, "waypoints", *POINTS)
_REDUCED = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}


def reduced_flag(stored: tuple[int, int], size: tuple[int, int] | None) -> int:
    """The cv2.imdecode flag that decodes a JPEG of `stored` (width, height) px at the
    smallest of 1/8, 1/4, 1/2 of it that is still at least `size` (the rest is a resize);
    full size when `size` is None or larger."""
    for k in (8, 4, 2):
        if size is not None and stored[0] >= size[0] * k and stored[1] >= size[1] * k:
            return _REDUCED[k]
    return cv2.IMREAD_COLOR


def decode_jpeg(data: bytes, flag: int = cv2.IMREAD_COLOR, size: tuple[int, int] | None = None,
                out: np.ndarray | None = None) -> np.ndarray:
    """JPEG bytes -> (3, H, W) uint8 RGB (into `out` when given); decoded with `flag`
    (`reduced_flag`), then resized to `size` (width, height) px when it still differs. The
    planes come from cv2.split written into `out`'s planes, far cheaper than a transposing
    copy."""
    im = cv2.imdecode(np.frombuffer(data, np.uint8), flag)
    if im is None:
        raise ValueError("JPEG does not decode")
    if size is not None and (im.shape[1], im.shape[0]) != tuple(size):
        im = cv2.resize(im, size, interpolation=cv2.INTER_AREA)
    if out is None:
        out = np.empty((3, *im.shape[:2]), np.uint8)
    cv2.split(im, [out[2], out[1], out[0]])  # B, G, R planes straight into R, G, B
    return out


class ClipDataset(Dataset):
    """Clips of `frames` frames of the `split` of the dataset at `root` (module docstring).

    cameras: camera columns to stack (default: all, in info.json order); size: (width,
    height) px to decode to (default: as stored); lidar: also return the current frame's
    points; cache_row_groups: row groups (camera bytes) kept per worker; preload: decode every
    frame once at construction into one (rows, V, 3, H, W) uint8 array (rows x V x 3 x H x W
    bytes of memory, shared with forked DataLoader workers) so items only gather frames: for
    training many epochs at a small resolution; verify: check each shard's SHA-256 against the
    manifest when it is first opened (about a second per GB; its size is always checked, and
    every page read is CRC-checked either way). Batch with `collate_fn=ClipDataset.collate`
    (module docstring)."""

    def __init__(self, root: str | Path, split: str = "train", frames: int = 3,
                 cameras: tuple[str, ...] | None = None, size: tuple[int, int] | None = None,
                 lidar: bool = False, cache_row_groups: int = 4, preload: bool = False,
                 verify: bool = True):
        self.root = Path(root)
        self.verify = verify
        info_path, manifest_path = self.root / INFO, self.root / MANIFEST
        for p in (info_path, manifest_path):
            if not p.exists():
                raise FileNotFoundError(f"{p}: not a complete dataset (run drivecot-generate)")
        self.info = json.loads(info_path.read_text())
        version = self.info.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ValueError(f"{info_path}: schema_version {version!r} is not this reader's "
                             f"{SCHEMA_VERSION!r} (2 added near_point): record the dataset "
                             f"again with drivecot-generate")
        manifest = json.loads(manifest_path.read_text())
        known = list(self.info["cameras"])
        self.cameras = tuple(cameras or known)
        for c in self.cameras:
            if c not in known:
                raise ValueError(f"{info_path}: camera {c!r} is not in the dataset ({known})")
        if frames < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        if lidar and self.info.get("lidar") is None:
            raise ValueError(f"{info_path}: the dataset has no LiDAR (generated --no-lidar)")
        self.frames, self.size, self.lidar = frames, size, lidar
        cam0 = self.info["cameras"][self.cameras[0]]
        self.flag = reduced_flag((cam0["width"], cam0["height"]), size)
        self.shards = [s for s in manifest["shards"] if s["split"] == split]
        if not self.shards:
            splits = sorted({s["split"] for s in manifest["shards"]})
            raise ValueError(f"{manifest_path}: no shard of split {split!r} (splits: {splits})")
        tables, where = [], []
        self._verified: set[int] = set()
        for k in range(len(self.shards)):
            pf = self._open(k)
            tables.append(self._checked(k, lambda pf=pf: pf.read(columns=list(LABELS))))
            groups = [pf.metadata.row_group(g).num_rows for g in range(pf.num_row_groups)]
            starts = np.concatenate([[0], np.cumsum(groups)[:-1]])
            rows = np.arange(sum(groups))
            g = np.searchsorted(starts, rows, side="right") - 1
            where.append(np.stack([np.full(len(rows), k), g, rows - starts[g]], axis=1))
        labels = pa.concat_tables(tables)
        self.where = np.concatenate(where)  # (rows, 3): shard, row group, row in group
        self.labels = {n: self._column(labels, n) for n in LABELS}
        ep, fr = self.labels["episode_index"], self.labels["frame_index"]
        self.first = np.arange(len(ep)) - fr  # row of each row's episode start
        if np.any(ep[self.first] != ep):
            raise ValueError(f"{self.root}: frames of a scenario are not contiguous")
        self.cache_row_groups = cache_row_groups
        self._files: dict[int, pq.ParquetFile] = {}
        self._cache: OrderedDict[tuple[int, int], pa.Table] = OrderedDict()
        self._pool = SlotPool()
        cam = self.info["cameras"][self.cameras[0]]
        self.hw = (size[1], size[0]) if size else (cam["height"], cam["width"])
        self._frames = self._decode_all() if preload else None

    def _open(self, shard: int) -> pq.ParquetFile:
        """Shard `shard` of the split, its size checked against the manifest (a truncated or
        replaced file fails here, naming it) and its pages' CRC32 verified on every read."""
        s = self.shards[shard]
        path = self.root / s["path"]
        size = path.stat().st_size if path.exists() else None
        if size != s["bytes"]:
            raise ValueError(f"{path}: {size} bytes where the manifest says {s['bytes']}: the "
                             f"shard is missing, truncated or replaced (regenerate it)")
        if self.verify and shard not in self._verified:
            digest = sha256(path)
            if digest != s["sha256"]:
                raise ValueError(f"{path}: SHA-256 {digest} where the manifest says "
                                 f"{s['sha256']}: the shard is damaged (regenerate it)")
            self._verified.add(shard)
        return self._checked(shard, lambda: pq.ParquetFile(path,
                                                           page_checksum_verification=True))

    def _checked(self, shard: int, read):
        """`read()`, a corrupt shard's error turned into a ValueError naming the file."""
        try:
            return read()
        except (OSError, pa.ArrowInvalid) as e:
            raise ValueError(f"{self.root / self.shards[shard]['path']}: corrupt shard ({e}); "
                             f"its manifest SHA-256 is {self.shards[shard]['sha256']}") from e

    def _decode_all(self) -> np.ndarray:
        frames = np.empty((len(self), len(self.cameras), 3, *self.hw), np.uint8)
        for r in range(len(self)):
            self._decode_row(r, frames[r])
        self._cache.clear()
        return frames

    def _decode_row(self, r: int, out: np.ndarray) -> None:
        """Decode row `r`'s cameras into `out` (V, 3, H, W)."""
        shard, group, row = self.where[r]
        t = self._group(int(shard), int(group))
        for v, cam in enumerate(self.cameras):
            decode_jpeg(t.column(cam)[int(row)].as_py(), self.flag, self.size, out[v])

    @staticmethod
    def _column(table: pa.Table, name: str) -> np.ndarray:
        col = table.column(name)
        if name == "waypoints":
            return np.asarray(col.combine_chunks().flatten().flatten(), np.float32
                              ).reshape(-1, 10, 2)
        if name in POINTS:
            return np.asarray(col.combine_chunks().flatten(), np.float32).reshape(-1, 2)
        arr = col.to_numpy()
        if name in NUMBERS or name == "timestamp":
            return arr.astype(np.float32)
        return arr.astype(np.int64)

    def __len__(self) -> int:
        return len(self.where)

    def _group(self, shard: int, group: int) -> pa.Table:
        key = (shard, group)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        if shard not in self._files:
            self._files[shard] = self._open(shard)
        cols = list(self.cameras) + (["lidar"] if self.lidar else [])
        t = self._checked(shard, lambda: self._files[shard].read_row_group(group, columns=cols))
        self._cache[key] = t
        if len(self._cache) > self.cache_row_groups:
            self._cache.popitem(last=False)
        return t

    def clip_rows(self, i: int) -> np.ndarray:
        """(T,) dataset rows of item `i`'s clip, oldest first."""
        return np.maximum(i - np.arange(self.frames - 1, -1, -1), self.first[i])

    def _clip(self, i: int, out: np.ndarray) -> None:
        """Item `i`'s images into `out` (V, T, 3, H, W) uint8."""
        rows = self.clip_rows(i)
        if self._frames is not None:
            out[:] = self._frames[rows].swapaxes(0, 1)
        else:
            for k, r in enumerate(rows):
                self._decode_row(int(r), out[:, k])

    def _lidar(self, i: int) -> np.ndarray:
        """(N, 4) float32 points of row `i`."""
        shard, group, row = self.where[i]
        pts = self._group(int(shard), int(group)).column("lidar")[int(row)].values
        return pts.flatten().to_numpy().reshape(-1, 4).copy()

    def _indices(self, indices: Sequence[int]) -> np.ndarray:
        idx = np.asarray(indices, np.int64).reshape(-1)
        bad = (idx < -len(self)) | (idx >= len(self))
        if np.any(bad):
            raise IndexError(f"index {idx[bad][0]} out of range for {len(self)} samples")
        return idx % len(self)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        i = int(self._indices([i])[0])
        images = np.empty((len(self.cameras), self.frames, 3, *self.hw), np.uint8)
        self._clip(i, images)
        item = {n: torch.tensor(a[i]) for n, a in self.labels.items()}
        item["images"] = torch.from_numpy(images)
        if self.lidar:
            item["lidar"] = torch.from_numpy(self._lidar(i))
        return item

    def __getitems__(self, indices: Sequence[int]) -> ClipBatch:
        """The items `indices` as one `ClipBatch` (what a DataLoader fetches per batch): the
        clips decoded into one (B, V, T, 3, H, W) tensor, in a DataLoader worker one in a
        reused shared-memory slot (module docstring)."""
        idx = self._indices(indices)
        shape = (len(idx), len(self.cameras), self.frames, 3, *self.hw)
        slot = self._pool.take(int(np.prod(shape))) if get_worker_info() is not None else None
        images = slot.lend(shape) if slot is not None else torch.empty(shape, dtype=torch.uint8)
        array = images.numpy()
        for k, i in enumerate(idx):
            self._clip(int(i), array[k])
        labels = {n: a[idx] for n, a in self.labels.items()}
        lidar = [self._lidar(int(i)) for i in idx] if self.lidar else None
        return ClipBatch(images, labels, lidar, slot)

    @staticmethod
    def collate(batch: ClipBatch | list[dict[str, torch.Tensor]]
                ) -> dict[str, torch.Tensor | list[torch.Tensor]] | SharedBatch:
        """The DataLoader `collate_fn` for ClipDataset: passes a `ClipBatch` on collated
        without a copy (in a worker as the object the DataLoader pickles to the batch dict);
        anything else (a list of items, e.g. from a wrapping Dataset) goes to torch's
        default_collate."""
        if isinstance(batch, ClipBatch):
            return batch.collated
        return default_collate(batch)

    def __getstate__(self) -> dict:  # open files, caches and slots stay with each worker
        state = self.__dict__.copy()
        state["_files"], state["_cache"], state["_pool"] = {}, OrderedDict(), SlotPool()
        return state


__all__ = ["LABELS", "ClipBatch", "ClipDataset", "decode_jpeg", "reduced_flag"]
