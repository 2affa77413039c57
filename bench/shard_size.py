"""Shard bytes per sample with the writer's options (every Parquet leaf column keyed, so nested
columns such as LiDAR are zstd-compressed) against the options keyed by top-level column
names (nested leaves uncompressed, as shards were written before), in one run: the same
rows, written both ways, and each read back in full (s per shard, the reader's cost).

Data: --data DIR (a dataset with LiDAR), or the README's default dataset generated into a
temporary folder. Prints one JSON object as its last line: kb_per_sample, the baseline's,
size_ratio (target <= 0.75: shards at least 25 % smaller), read_s and the baseline's.
"""

from __future__ import annotations

import argparse
import io
import json
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from dataset.config import GenerateConfig
from dataset.generate import DEFAULT_LIMIT, generate
from dataset.schema import cameras_of
from dataset.shards import ROW_GROUP, writer_options
from scenarios.route_sets import builtin_routes


def _by_name(schema: pa.Schema) -> dict:
    """The writer's options keyed by top-level names (the baseline)."""
    cams = set(cameras_of(schema))
    opts = writer_options(schema)
    opts["compression"] = {f.name: "none" if f.name in cams else "zstd" for f in schema}
    return opts


def _write_read(table: pa.Table, opts: dict, path: Path) -> tuple[int, float]:
    with pq.ParquetWriter(path, table.schema, **opts) as w:
        w.write_table(table, row_group_size=ROW_GROUP)
    t0 = time.perf_counter()
    pq.read_table(path)
    return path.stat().st_size, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=None)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = a.data
        if root is None:
            root = Path(tmp) / "ds"
            generate(builtin_routes("train"), "train", root, GenerateConfig(), workers=2,
                     limit=DEFAULT_LIMIT, stream=io.StringIO())
        manifest = json.loads((root / "meta/manifest.json").read_text())
        rows = new_b = old_b = 0
        new_s = old_s = 0.0
        for k, sh in enumerate(manifest["shards"]):
            table = pq.read_table(root / sh["path"])
            rows += table.num_rows
            b, s = _write_read(table, writer_options(table.schema), Path(tmp) / f"n{k}.pq")
            new_b, new_s = new_b + b, new_s + s
            b, s = _write_read(table, _by_name(table.schema), Path(tmp) / f"o{k}.pq")
            old_b, old_s = old_b + b, old_s + s
    print(json.dumps({"kb_per_sample": round(new_b / rows / 1024, 1),
                      "baseline_kb_per_sample": round(old_b / rows / 1024, 1),
                      "size_ratio": round(new_b / old_b, 3), "read_s": round(new_s, 3),
                      "baseline_read_s": round(old_s, 3), "samples": rows,
                      "shards": len(manifest["shards"]), "data": str(a.data or "default")}))


if __name__ == "__main__":
    main()
