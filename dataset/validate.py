"""`drivecot-validate DIR`: check a dataset folder against its own metadata.

Checks meta/info.json (schema version, features), meta/manifest.json (schema version, total
rows), every listed shard (exists, size, sha256, row count against the manifest and the Parquet
metadata, schema against info.json's features, every JPEG decodes at the camera size of
info.json, its scenarios are in meta/scenarios.parquet with this split and episode index and in
the manifest entry, rows sorted by `index`), shard files the manifest does not list, split names
(manifest, directory, info.json, scenarios.parquet) and the global `index` (0..rows-1, each
once). Problems are collected, not raised: a broken shard is reported by its path and the others
are still checked. Shards are streamed by row groups (`ParquetFile.iter_batches`), so memory
stays bounded by a batch of rows plus one bit per row.

Prints each problem to stderr as found and one JSON line at the end:
{"ok": bool, "shards": n, "rows": n, "problems": [...]}; exit code 0 when clean, 1 otherwise.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dataset import schema

BATCH_ROWS = 32
"""Rows per streamed batch (six 1600x900 JPEGs a row: a few tens of MB a batch)."""
READ_ERRORS = (pa.ArrowException, OSError, ValueError, KeyError)
"""What a corrupt or truncated Parquet file raises on reading (a finding, not a crash)."""
_ENTRY = {"path": str, "split": str, "rows": int, "bytes": int, "sha256": str, "scenarios": list}
"""The fields of a manifest shard entry and their JSON types."""
MAX_ROW_PROBLEMS = 5
"""Per shard and kind of row problem, the rows reported one by one (the rest are counted)."""


@dataclass
class Report:
    """What validation found: shards checked, rows read, problems (one line each)."""

    shards: int = 0
    rows: int = 0
    problems: list[str] = field(default_factory=list)

    def add(self, where: str, what: str) -> None:
        line = " ".join(f"{where}: {what}".split())  # one line, even for multi-line errors
        self.problems.append(line)
        print(line, file=sys.stderr)

    def summary(self) -> dict:
        return {"ok": not self.problems, "shards": self.shards, "rows": self.rows,
                "problems": self.problems}


@dataclass
class _Meta:
    """What the shard checks compare against (empty where the metadata could not be read)."""

    features: dict | None = None
    cameras: dict[str, tuple[int, int]] = field(default_factory=dict)  # id -> (width, height)
    scenarios: dict[str, tuple[str, int]] = field(default_factory=dict)  # id -> (split, episode)
    have_scenarios: bool = False
    total_rows: int = 0


def _load_json(path: Path, report: Report, root: Path) -> dict | None:
    where = str(path.relative_to(root))
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        report.add(where, f"unreadable ({e})")
        return None
    if not isinstance(data, dict):
        report.add(where, "not a JSON object")
        return None
    if data.get("schema_version") != schema.SCHEMA_VERSION:
        report.add(where, f"schema_version {data.get('schema_version')!r} is not "
                          f"{schema.SCHEMA_VERSION!r}")
    return data


def _normalised(features: dict) -> dict:
    """Features as they read back from JSON (class-name keys become strings)."""
    return json.loads(json.dumps(features))


def _check_info(info: dict, meta: _Meta, report: Report) -> None:
    where = "meta/info.json"
    features = info.get("features")
    if not isinstance(features, dict) or not features:
        report.add(where, "no features")
    else:
        meta.features = features
    cameras = info.get("cameras")
    if not isinstance(cameras, dict):
        report.add(where, "no cameras")
        return
    for cam, spec in cameras.items():
        try:
            meta.cameras[cam] = (int(spec["width"]), int(spec["height"]))
        except (KeyError, TypeError, ValueError):
            report.add(where, f"camera {cam}: no integer width / height")


def _check_scenarios(root: Path, info: dict | None, meta: _Meta, report: Report) -> None:
    where = "meta/scenarios.parquet"
    try:
        t = pq.read_table(root / where, columns=["scenario_id", "split", "episode_index"])
    except READ_ERRORS as e:
        report.add(where, f"unreadable ({e})")
        return
    ids, splits, episodes = (t.column(c).to_pylist() for c in t.column_names)
    meta.scenarios = {i: (s, e) for i, s, e in zip(ids, splits, episodes, strict=True)}
    meta.have_scenarios = True
    if len(meta.scenarios) != len(ids):
        report.add(where, f"{len(ids) - len(meta.scenarios)} duplicate scenario ids")
    if info is None or not isinstance(info.get("splits"), dict):
        report.add("meta/info.json", "no splits")
        return
    for split, listed in info["splits"].items():
        want = {i for i, (s, _) in meta.scenarios.items() if s == split}
        differ = set(listed) ^ want
        if differ:
            report.add("meta/info.json", f"split {split!r}: {len(differ)} scenarios differ "
                                         f"from scenarios.parquet, first {sorted(differ)[:3]}")
    unknown = set(splits) - set(info["splits"])
    if unknown:
        report.add(where, f"splits {sorted(unknown)} are not in info.json")
    for d in sorted((root / "data").glob("*/")):
        if d.name not in info["splits"]:
            report.add(f"data/{d.name}", "split directory not in info.json's splits")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


class _RowProblems:
    """Counts row problems of one shard by kind and reports the first few rows of each."""

    def __init__(self, where: str, report: Report):
        self.where, self.report, self.counts = where, report, {}

    def add(self, what: str, detail: str) -> None:
        n = self.counts.get(what, 0) + 1
        self.counts[what] = n
        if n <= MAX_ROW_PROBLEMS:
            self.report.add(self.where, f"{what}: {detail}")

    def close(self) -> None:
        for what, n in self.counts.items():
            if n > MAX_ROW_PROBLEMS:
                self.report.add(self.where, f"{what}: {n} rows in all")


def _check_batch(batch, cams: list[str], meta: _Meta, split: str, seen: np.ndarray,
                 rows: _RowProblems, last_index: int) -> int:
    """Checks one record batch (JPEGs, scenarios, index); returns its last index."""
    index = batch.column("index").to_numpy(zero_copy_only=False).astype(np.int64)
    for cam in cams:
        width, height = meta.cameras.get(cam, (None, None))
        for k, buf in enumerate(batch.column(cam).to_pylist()):
            img = None if buf is None else cv2.imdecode(np.frombuffer(buf, np.uint8),
                                                        cv2.IMREAD_COLOR)
            if img is None:
                rows.add(f"{cam} JPEG does not decode", f"index {index[k]}")
            elif width is not None and img.shape[:2] != (height, width):
                rows.add(f"{cam} JPEG size is not {width}x{height}",
                         f"index {index[k]} is {img.shape[1]}x{img.shape[0]}")
    if meta.have_scenarios:
        for sid, episode in {(s, e) for s, e in zip(batch.column("scenario_id").to_pylist(),
                                                    batch.column("episode_index").to_pylist(),
                                                    strict=True)}:
            known = meta.scenarios.get(sid)
            if known is None:
                rows.add("scenario not in meta/scenarios.parquet", sid)
            elif known != (split, episode):
                rows.add("scenario split / episode_index differ from meta/scenarios.parquet",
                         f"{sid} is ({split}, {episode}) here, {known} there")
    order = np.concatenate([[last_index], index])
    if np.any(np.diff(order) <= 0):
        rows.add("rows not sorted by index", f"near index {index[0]}")
    inside = (index >= 0) & (index < len(seen))
    for i in index[~inside]:
        rows.add("index out of 0..total_rows-1", str(i))
    uniq, counts = np.unique(index[inside], return_counts=True)
    for i in np.union1d(uniq[counts > 1], uniq[seen[uniq]]):
        rows.add("index appears more than once", str(i))
    seen[uniq] = True
    return int(index[-1]) if len(index) else last_index


def _check_shard(root: Path, entry: dict, meta: _Meta, seen: np.ndarray, report: Report
                 ) -> None:
    rel = entry["path"]
    parts = Path(rel).parts
    if len(parts) != 3 or parts[0] != "data" or ".." in parts:
        report.add(rel, "not a path data/<split>/<file>: not checked")
        return
    path, split = root / rel, parts[1]  # the directory names the split
    if not path.is_file():
        report.add(rel, "listed in the manifest but missing")
        return
    report.shards += 1
    if entry["split"] != split:
        report.add(rel, f"manifest split {entry['split']!r} does not match its directory")
    size = path.stat().st_size
    if size != entry["bytes"]:
        report.add(rel, f"{size} bytes, manifest says {entry['bytes']} (truncated?)")
    digest = _sha256(path)
    if digest != entry["sha256"]:
        report.add(rel, f"sha256 {digest} does not match the manifest's {entry['sha256']}")
    try:
        pf = pq.ParquetFile(path)
    except READ_ERRORS as e:
        report.add(rel, f"not a readable Parquet file ({e})")
        return
    if pf.metadata.num_rows != entry["rows"]:
        report.add(rel, f"Parquet metadata has {pf.metadata.num_rows} rows, manifest says "
                        f"{entry['rows']}")
    sch = pf.schema_arrow
    if meta.features is not None:
        got = _normalised(schema.features(sch))
        diff = sorted(set(got) ^ set(meta.features)) + sorted(
            n for n in set(got) & set(meta.features) if got[n] != meta.features[n])
        if diff:
            report.add(rel, f"schema differs from info.json's features in {diff}")
    cams = schema.cameras_of(sch)
    missing = [c for c in ("index", "scenario_id", "episode_index") if c not in sch.names]
    if missing:
        report.add(rel, f"no {missing} column: rows not checked")
        return
    rows = _RowProblems(rel, report)
    read, ids, last = 0, set(), -1
    try:
        for batch in pf.iter_batches(batch_size=BATCH_ROWS,
                                     columns=[*cams, "index", "scenario_id", "episode_index"]):
            last = _check_batch(batch, cams, meta, split, seen, rows, last)
            ids.update(batch.column("scenario_id").to_pylist())
            read += batch.num_rows
    except READ_ERRORS as e:
        report.add(rel, f"unreadable after {read} rows ({e})")
    rows.close()
    report.rows += read
    if read != entry["rows"]:
        report.add(rel, f"read {read} rows, manifest says {entry['rows']}")
    if ids != set(entry["scenarios"]):
        report.add(rel, f"scenarios {sorted(ids)} differ from the manifest's "
                        f"{sorted(entry['scenarios'])}")



def _manifest_shards(manifest: dict, report: Report) -> list[dict]:
    """The well-formed shard entries of the manifest (the others are reported)."""
    shards = manifest.get("shards")
    if not isinstance(shards, list):
        report.add("meta/manifest.json", "no shards list")
        return []
    good = []
    for k, e in enumerate(shards):
        bad = [n for n, t in _ENTRY.items() if not isinstance(e, dict)
               or not isinstance(e.get(n), t) or isinstance(e.get(n), bool)]
        if bad:
            report.add("meta/manifest.json", f"shard entry {k}: {bad} missing or mistyped")
        else:
            good.append(e)
    return good


def validate(root: Path) -> Report:
    """Run every check on the dataset folder `root`; never raises on a broken dataset."""
    report, meta = Report(), _Meta()
    info = _load_json(root / "meta" / "info.json", report, root)
    if info is not None:
        _check_info(info, meta, report)
    _check_scenarios(root, info, meta, report)
    manifest = _load_json(root / "meta" / "manifest.json", report, root)
    shards = _manifest_shards(manifest, report) if manifest is not None else []
    if manifest is not None:
        total = manifest.get("total_rows")
        if not isinstance(total, int) or total < 0:
            report.add("meta/manifest.json", f"total_rows {total!r} is not a count")
        meta.total_rows = total if isinstance(total, int) and total > 0 else 0
        listed = sum(e["rows"] for e in shards)
        if listed != meta.total_rows:
            report.add("meta/manifest.json", f"total_rows {meta.total_rows}, shards list {listed}")
        if info is not None and info.get("total_rows") != meta.total_rows:
            report.add("meta/info.json", f"total_rows {info.get('total_rows')}, manifest says "
                                         f"{meta.total_rows}")
    seen = np.zeros(meta.total_rows, bool)
    for entry in shards:
        _check_shard(root, entry, meta, seen, report)
    listed_paths = {e["path"] for e in shards}
    for path in sorted((root / "data").glob("*/shard-*.parquet")):
        rel = path.relative_to(root).as_posix()
        if rel not in listed_paths:
            report.add(rel, "shard file not in the manifest")
    missing = np.flatnonzero(~seen)
    if len(missing):
        report.add("index", f"{len(missing)} of 0..{meta.total_rows - 1} missing, first "
                            f"{missing[:MAX_ROW_PROBLEMS].tolist()}")
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: validate DIR, print problems (stderr) and the JSON summary line; 0 when clean."""
    p = argparse.ArgumentParser(prog="drivecot-validate", description=__doc__.splitlines()[0])
    p.add_argument("dir", type=Path, help="dataset folder (holds meta/ and data/)")
    a = p.parse_args(argv)
    report = validate(a.dir)
    print(json.dumps(report.summary()))
    return 0 if not report.problems else 1


if __name__ == "__main__":
    sys.exit(main())
