"""Parts and shards on small hand-made tables: what a worker writes is what the packer reads."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dataset.shards import PART_SUFFIX, done_parts, pack, part_path, write_part

SCHEMA = pa.schema([("scenario_id", pa.string()), ("index", pa.int64()),
                    ("front", pa.binary()),
                    ("lidar", pa.list_(pa.list_(pa.float32(), 4)))])


def _rows(sid: str, n: int, seed: int) -> pa.Table:
    rng = np.random.default_rng(seed)
    points = [rng.normal(size=(int(k), 4)).astype(np.float32) for k in rng.integers(0, 9, n)]
    return pa.table({"scenario_id": [sid] * n, "index": np.full(n, -1, np.int64),
                     "front": [rng.bytes(int(k)) for k in rng.integers(1, 50, n)],
                     "lidar": pa.array([p.tolist() for p in points], SCHEMA.field("lidar").type)},
                    schema=SCHEMA)


def test_parts_round_trip_their_rows_and_info(tmp_path):
    tables = {"a": _rows("a", 5, 0), "b": _rows("b", 0, 1), "c": _rows("c", 11, 2)}
    for sid, t in tables.items():
        path = write_part(tmp_path, sid, t, {"meta": {"frames": t.num_rows}, "sid": sid})
        assert path == part_path(tmp_path, sid) and path.suffix == PART_SUFFIX
    (tmp_path / "parts" / f"d{PART_SUFFIX}.tmp").write_bytes(b"killed mid-write")
    info = done_parts(tmp_path)
    assert info == {sid: {"meta": {"frames": t.num_rows}, "sid": sid}
                    for sid, t in tables.items()}
    assert not list((tmp_path / "parts").glob("*.tmp"))
    manifest = pack(tmp_path, {"train": ["c", "b"], "val": ["a"]}, SCHEMA, 256.0)
    assert manifest["total_rows"] == 16 and [s["rows"] for s in manifest["shards"]] == [11, 5]
    got = [pq.read_table(tmp_path / s["path"]) for s in manifest["shards"]]
    for t, (sid, first) in zip(got, (("c", 0), ("a", 11)), strict=True):
        want = tables[sid].set_column(1, "index", pa.array(np.arange(first, first + t.num_rows)))
        assert t.equals(want)
    assert json.loads(json.dumps(manifest)) == manifest


def test_shards_written_in_threads_equal_those_written_one_by_one(tmp_path):
    ids = [f"s{k}" for k in range(5)]
    manifests = []
    for threads in (1, 3):
        root = tmp_path / str(threads)
        for k, sid in enumerate(ids):
            write_part(root, sid, _rows(sid, 3 + k, k), {})
        manifests.append(pack(root, {"train": ids[:4], "test": ids[4:]}, SCHEMA, 1e-4,
                              threads=threads))
    assert manifests[0] == manifests[1]
    assert [(s["split"], s["scenarios"]) for s in manifests[0]["shards"]] == [
        ("train", ["s0"]), ("train", ["s1"]), ("train", ["s2"]), ("train", ["s3"]),
        ("test", ["s4"])]


def test_nested_columns_are_compressed_and_jpeg_columns_are_not(tmp_path):
    schema = SCHEMA.append(pa.field("CAM_FRONT", pa.binary()))
    t = _rows("a", 40, 3)
    t = t.append_column("CAM_FRONT", pa.array([b"\xff\xd8jpeg"] * 40, pa.binary()))
    write_part(tmp_path, "a", t, {})
    manifest = pack(tmp_path, {"train": ["a"]}, schema, 256.0)
    meta = pq.read_metadata(tmp_path / manifest["shards"][0]["path"])
    codec = {meta.schema.column(i).path: meta.row_group(0).column(i).compression
             for i in range(meta.num_columns)}
    assert codec["lidar.list.element.list.element"] == "ZSTD"  # a nested leaf
    assert codec["CAM_FRONT"] == "UNCOMPRESSED" and codec["index"] == "ZSTD"
    assert pq.read_table(tmp_path / manifest["shards"][0]["path"]).equals(
        t.set_column(1, "index", pa.array(np.arange(40))))
