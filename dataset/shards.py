"""Files of a dataset folder: per-scenario parts while generating, then size-capped shards, the
manifest, meta/info.json and meta/scenarios.parquet.

Every file is written to "<name>.tmp" and renamed when complete (`atomic_write`), so a killed
run leaves either the whole file or none. While generating, each finished scenario is one part
`parts/<scenario id>.arrow` (an uncompressed Arrow IPC file: about ten times cheaper to write
than Parquet, and memory-mapped by the packer, which encodes the rows once) carrying its
scenario row, class counts and timing in the schema metadata (key `drivecot.part`): the parts
are the resume record. Once every job is done, `pack` numbers the rows (global `index` in
split order train, val, test, then episode index, then frame index), writes
`data/<split>/shard-NNNNN.parquet` (a new shard once one holds `shard_mb` MB of rows as
recorded, Arrow's in-memory size; `ROW_GROUP` rows per row group so readers fetch little per
clip; JPEG columns stored as they are, the others zstd-compressed), the manifest (rows, bytes
and SHA-256 per shard) and removes the parts.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dataset.schema import SCHEMA_VERSION, cameras_of

ROW_GROUP = 8
PART_KEY = b"drivecot.part"
PART_SUFFIX = ".arrow"
MANIFEST = "meta/manifest.json"
INFO = "meta/info.json"
SCENARIOS = "meta/scenarios.parquet"
SPLIT_ORDER = ("train", "val", "test")


@contextmanager
def atomic_write(path: Path) -> Iterator[Path]:
    """Yield a temporary path next to `path`; rename it to `path` when the block succeeds,
    delete it when the block raises."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json(path: Path, obj: object) -> None:
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1, sort_keys=False))


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@functools.cache
def _leaf_paths(schema: pa.Schema) -> tuple[str, ...]:
    """The Parquet leaf column paths of `schema` ("waypoints.list.element.list.element"): the
    writer's per-column options are keyed by them, so a nested column keyed by its top-level
    name alone would be written uncompressed."""
    sink = pa.BufferOutputStream()
    pq.write_table(schema.empty_table(), sink)
    meta = pq.read_metadata(pa.BufferReader(sink.getvalue()))
    return tuple(meta.schema.column(i).path for i in range(meta.num_columns))


def writer_options(schema: pa.Schema) -> dict:
    """JPEG columns stored as they are, every other leaf (nested ones too) zstd."""
    cams = set(cameras_of(schema))
    return {"compression": {p: "none" if p.split(".")[0] in cams else "zstd"
                            for p in _leaf_paths(schema)},
            "use_dictionary": [f.name for f in schema if f.name not in cams
                               and (pa.types.is_string(f.type) or pa.types.is_integer(f.type))],
            "write_statistics": [f.name for f in schema if f.name not in cams],
            "write_page_checksum": True}  # CRC32 per page: readers verify what they read


def part_path(root: Path, scenario_id: str) -> Path:
    return root / "parts" / f"{scenario_id}{PART_SUFFIX}"


def write_part(root: Path, scenario_id: str, table: pa.Table, info: dict) -> Path:
    """Write one finished scenario's rows with `info` (JSON-able) in the schema metadata."""
    path = part_path(root, scenario_id)
    table = table.replace_schema_metadata({PART_KEY: json.dumps(info).encode()})
    with atomic_write(path) as tmp, pa.ipc.new_file(tmp, table.schema) as writer:
        writer.write_table(table)
    return path


def _open_part(path: Path) -> pa.ipc.RecordBatchFileReader:
    return pa.ipc.open_file(pa.memory_map(str(path)))


def read_part_info(path: Path) -> dict:
    """The metadata a part was written with."""
    return json.loads(_open_part(path).schema.metadata[PART_KEY])


def done_parts(root: Path) -> dict[str, dict]:
    """scenario id -> part info of every complete part under root/parts (stale .tmp files
    from a killed run are removed)."""
    d = root / "parts"
    if not d.is_dir():
        return {}
    for tmp in d.glob("*.tmp"):
        tmp.unlink()
    return {p.name.removesuffix(PART_SUFFIX): read_part_info(p)
            for p in sorted(d.glob(f"*{PART_SUFFIX}"))}


@dataclass
class _Shard:
    """One shard to write: its split, its number in the split and its scenarios' rows."""

    split: str
    number: int
    tables: list[tuple[str, pa.Table]] = field(default_factory=list)
    nbytes: int = 0

    def add(self, scenario_id: str, table: pa.Table) -> None:
        self.tables.append((scenario_id, table))
        self.nbytes += table.nbytes

    def write(self, root: Path, schema: pa.Schema, opts: dict) -> dict:
        """Write "<path>.tmp", rename it and return the shard's manifest entry."""
        rel = f"data/{self.split}/shard-{self.number:05d}.parquet"
        path = root / rel
        with atomic_write(path) as tmp, pq.ParquetWriter(tmp, schema, **opts) as writer:
            for _, t in self.tables:
                writer.write_table(t, row_group_size=ROW_GROUP)
        return {"path": rel, "split": self.split, "rows": sum(t.num_rows for _, t in self.tables),
                "bytes": path.stat().st_size, "sha256": sha256(path),
                "scenarios": [sid for sid, _ in self.tables]}


def pack(root: Path, ids_by_split: dict[str, list[str]], schema: pa.Schema, shard_mb: float,
         threads: int = 2) -> dict:
    """Write the shards from the parts (module docstring), `threads` shards at a time (Parquet
    encoding and hashing release the GIL), and return the manifest. Parts are not removed
    here (see `remove_parts`), so a crash while packing loses nothing."""
    index = 0
    shards: list[_Shard] = []
    for split in SPLIT_ORDER:
        shard: _Shard | None = None
        numbered = 0
        for sid in ids_by_split.get(split, []):
            t = _open_part(part_path(root, sid)).read_all().replace_schema_metadata(None)
            if t.num_rows == 0:
                continue
            t = t.set_column(t.schema.get_field_index("index"), "index",
                             pa.array(np.arange(index, index + t.num_rows, dtype=np.int64)))
            index += t.num_rows
            if shard is None:
                shard = _Shard(split, numbered)
                shards.append(shard)
                numbered += 1
            shard.add(sid, t)
            if shard.nbytes >= shard_mb * 1e6:
                shard = None
    opts = writer_options(schema)
    with ThreadPoolExecutor(max(1, threads)) as pool:
        entries = list(pool.map(lambda sh: sh.write(root, schema, opts), shards))
    return {"schema_version": SCHEMA_VERSION, "total_rows": index, "shards": entries}


def remove_parts(root: Path) -> None:
    d = root / "parts"
    if d.is_dir():
        for p in d.iterdir():
            p.unlink()
        d.rmdir()


__all__ = ["INFO", "MANIFEST", "PART_SUFFIX", "ROW_GROUP", "SCENARIOS", "SPLIT_ORDER",
           "atomic_write", "done_parts", "pack", "part_path", "read_part_info", "remove_parts",
           "sha256", "write_json", "write_part", "writer_options"]
