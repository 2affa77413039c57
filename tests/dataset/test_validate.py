"""drivecot-validate: a clean synthetic dataset passes; each kind of damage is reported by the
path it is in, and validation carries on with the other shards."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from dataset.validate import main
from tests.dataset.helpers import jpeg, resign, write_dataset

SHARD = "data/train/shard-00001.parquet"  # the last train scenario: rows 8..11
TOTAL = 20


@pytest.fixture
def ds(tmp_path: Path) -> Path:
    return write_dataset(tmp_path / "ds")


def run(root: Path, capsys) -> dict:
    """The JSON summary line of `drivecot-validate root` (its last stdout line), checked
    against the exit code: 0 exactly when ok."""
    rc = main([str(root)])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == (0 if summary["ok"] else 1)
    assert summary["ok"] == (not summary["problems"])
    return summary


def problems_with(summary: dict, *words: str) -> list[str]:
    return [p for p in summary["problems"] if all(w in p for w in words)]


def rewrite(root: Path, rel: str, column: str, values: list) -> None:
    """Replace one column of a shard and re-sign the manifest entry."""
    t = pq.read_table(root / rel)
    t = t.set_column(t.schema.get_field_index(column), t.schema.field(column),
                     pa.array(values, t.schema.field(column).type))
    pq.write_table(t, root / rel)
    resign(root, rel)


def edit_json(path: Path, **changes) -> None:
    path.write_text(json.dumps(json.loads(path.read_text()) | changes))


def test_clean_dataset_passes(ds, capsys):
    s = run(ds, capsys)
    assert s == {"ok": True, "shards": 4, "rows": TOTAL, "problems": []}


def test_truncated_shard_is_reported_and_the_others_still_checked(ds, capsys):
    data = (ds / SHARD).read_bytes()
    (ds / SHARD).write_bytes(data[: len(data) // 2])
    s = run(ds, capsys)
    assert not s["ok"]
    assert problems_with(s, SHARD, "truncated") and problems_with(s, SHARD, "sha256")
    assert problems_with(s, SHARD, "not a readable Parquet file")
    assert problems_with(s, "index", "4 of 0..19 missing", "[8, 9, 10, 11]")
    assert s["rows"] == TOTAL - 4 and all(SHARD in p or p.startswith("index") for p in
                                          s["problems"])


def test_corrupted_pages_are_reported_without_a_crash(ds, capsys):
    data = bytearray((ds / SHARD).read_bytes())
    data[100:3000] = bytes(2900)  # zero the first pages, keep the footer
    (ds / SHARD).write_bytes(bytes(data))
    s = run(ds, capsys)
    assert problems_with(s, SHARD, "sha256")
    assert problems_with(s, SHARD, "unreadable after 0 rows", "Deserializing page header")
    assert problems_with(s, SHARD, "read 0 rows, manifest says 4")
    assert s["shards"] == 4 and s["rows"] == TOTAL - 4


def test_bad_and_wrongly_sized_jpegs(ds, capsys):
    rng = np.random.default_rng(0)
    cams = pq.read_table(ds / SHARD, columns=["CAM_BACK"]).column(0).to_pylist()
    rewrite(ds, SHARD, "CAM_BACK", [b"not a jpeg", jpeg(rng, 16, 16), *cams[2:]])
    s = run(ds, capsys)
    assert len(s["problems"]) == 2, s["problems"]
    assert problems_with(s, SHARD, "CAM_BACK JPEG does not decode", "index 8")
    assert problems_with(s, SHARD, "CAM_BACK JPEG size is not 32x24", "index 9 is 16x16")


def test_row_count_and_schema_mismatches(ds, capsys):
    manifest = ds / "meta" / "manifest.json"
    m = json.loads(manifest.read_text())
    m["shards"][0]["rows"] += 1
    m["total_rows"] += 1
    manifest.write_text(json.dumps(m))
    info = ds / "meta" / "info.json"
    features = json.loads(info.read_text())["features"]
    features["ego_speed_kmh"]["dtype"] = "double"
    edit_json(info, features=features, total_rows=TOTAL + 1)
    s = run(ds, capsys)
    first = m["shards"][0]["path"]
    assert problems_with(s, first, "Parquet metadata has 8 rows, manifest says 9")
    assert problems_with(s, first, "read 8 rows")
    assert len(problems_with(s, "schema differs", "ego_speed_kmh")) == 4
    assert problems_with(s, "index", "1 of 0..20 missing")


def test_schema_version_and_missing_features(ds, capsys):
    edit_json(ds / "meta" / "info.json", schema_version="drivecot.dataset/0", features={})
    s = run(ds, capsys)
    assert problems_with(s, "meta/info.json", "schema_version 'drivecot.dataset/0'")
    assert problems_with(s, "meta/info.json", "no features")


def test_index_gaps_duplicates_and_order(ds, capsys):
    rewrite(ds, SHARD, "index", [9, 8, 8, 30])
    s = run(ds, capsys)
    assert problems_with(s, SHARD, "not sorted")
    assert problems_with(s, SHARD, "index appears more than once: 8")
    assert problems_with(s, SHARD, "out of 0..total_rows-1: 30")
    assert problems_with(s, "index", "2 of 0..19 missing", "[10, 11]")


def test_unknown_scenarios_and_split_directories(ds, capsys):
    t = pq.read_table(ds / "meta" / "scenarios.parquet")
    pq.write_table(t.filter(pc.not_equal(t.column("scenario_id"), "train-0002")),
                   ds / "meta" / "scenarios.parquet")
    s = run(ds, capsys)
    assert problems_with(s, SHARD, "not in meta/scenarios.parquet: train-0002")
    assert problems_with(s, "meta/info.json", "split 'train'", "train-0002")


def test_shard_in_the_wrong_split_directory(ds, capsys):
    moved = "data/val/shard-00009.parquet"
    shutil.move(ds / SHARD, ds / moved)
    manifest = ds / "meta" / "manifest.json"
    manifest.write_text(manifest.read_text().replace(SHARD, moved))
    s = run(ds, capsys)
    assert problems_with(s, moved, "manifest split 'train' does not match its directory")
    assert problems_with(s, moved, "train-0002 is (val, 2) here, ('train', 2) there")


def test_missing_and_unlisted_shards(ds, capsys):
    shutil.copy(ds / SHARD, ds / "data/train/shard-00007.parquet")
    (ds / "data/test/shard-00000.parquet").unlink()
    (ds / "data/extra").mkdir()
    s = run(ds, capsys)
    assert problems_with(s, "data/test/shard-00000.parquet", "missing")
    assert problems_with(s, "data/train/shard-00007.parquet", "not in the manifest")
    assert problems_with(s, "data/extra", "not in info.json's splits")
    assert s["shards"] == 3 and s["rows"] == TOTAL - 4


def test_malformed_manifest_entries_are_reported_and_skipped(ds, capsys):
    manifest = ds / "meta" / "manifest.json"
    m = json.loads(manifest.read_text())
    m["shards"][0]["rows"] = "8"
    m["shards"][1]["path"] = "../outside.parquet"
    manifest.write_text(json.dumps(m))
    s = run(ds, capsys)
    assert problems_with(s, "meta/manifest.json", "shard entry 0: ['rows']")
    assert problems_with(s, "../outside.parquet", "not a path data/<split>/<file>")
    assert s["shards"] == 2
