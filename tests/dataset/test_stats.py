"""drivecot-stats: counts that match the rows, class names from info.json, only label columns
read, and the PNG charts written."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dataset import schema, stats
from dataset.plots import PALETTE
from tests.dataset.helpers import write_dataset


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("stats") / "ds")


def all_rows(root: Path, split: str) -> dict[str, list]:
    t = pa.concat_tables(pq.read_table(p, columns=list(stats.LABELS))
                         for p in sorted((root / "data" / split).glob("*.parquet")))
    return t.to_pydict()


def test_main_writes_charts_and_summary(ds, capsys):
    assert stats.main([str(ds)]) == 0
    out = ds / "stats"
    for name in ("ego_speed.png", "scenarios.png", "cot_labels.png", "decisions.png"):
        img = cv2.imread(str(out / name))
        assert img is not None and img.shape[0] > 200 and img.shape[1] > 300, name
        assert (img < 128).any(), name  # text and axes drawn
        for color in PALETTE[:3]:  # a bar of each split
            assert np.all(img == color, axis=2).any(), name
    s = json.loads((out / "summary.json").read_text())
    text = (out / "summary.txt").read_text()
    assert "rows: 20  train 12  val 4  test 4" in text and capsys.readouterr().out == text
    assert s["rows"] == 20 and s["rows_per_split"] == {"train": 12, "val": 4, "test": 4}
    assert s["scenarios_per_split"] == {"train": 3, "val": 1, "test": 1}
    assert s["scenarios_in_shards_per_split"] == s["scenarios_per_split"]


def test_counts_match_the_rows(ds):
    s = stats.summarise(ds)
    features = json.loads((ds / "meta" / "info.json").read_text())["features"]
    speeds = []
    for split in ("train", "val", "test"):
        rows = all_rows(ds, split)
        speeds += rows["ego_speed_kmh"]
        names = {int(k): v for k, v in features["final_decision"]["names"].items()}
        want = Counter(names[v] for v in rows["final_decision"])
        got = s["class_frequencies"]["final_decision"][split]
        assert {k: n for k, n in got.items() if n} == dict(want)
        assert set(got) == set(names.values())  # zero classes are kept
        assert s["class_frequencies"]["junction"][split]["true"] == sum(rows["junction"])
        assert sum(s["ego_speed_per_bin"][split]) == len(rows["ego_speed_kmh"])
        fast = np.mean(np.array(rows["ego_speed_kmh"]) > 60)
        assert s["fast_share_per_split"][split] == pytest.approx(fast)
    assert s["fast_share"] == pytest.approx(np.mean(np.array(speeds) > 60))
    assert 0 < s["fast_share"] < 1
    assert s["scenario_meta"]["time_of_day"]["train"] == {"day": 2, "sunset": 1, "night": 0}


def test_class_names_come_from_info_features(ds, tmp_path):
    root = Path(shutil.copytree(ds, tmp_path / "ds"))
    info = json.loads((root / "meta" / "info.json").read_text())
    info["features"]["final_decision"]["names"]["5"] = "stop"
    (root / "meta" / "info.json").write_text(json.dumps(info))
    freq = stats.summarise(root)["class_frequencies"]["final_decision"]["train"]
    assert "stop" in freq and "brake" not in freq


def test_reads_only_label_columns(ds, tmp_path, monkeypatch):
    asked = []
    real = pq.read_table

    def spy(path, columns=None, **kw):
        asked.append((Path(path).name, columns))
        return real(path, columns=columns, **kw)

    monkeypatch.setattr(stats.pq, "read_table", spy)
    stats.main([str(ds), "--out", str(tmp_path / "elsewhere")])
    assert (tmp_path / "elsewhere" / "summary.json").is_file()
    shards = [cols for name, cols in asked if name.startswith("shard-")]
    assert len(shards) == 4 and all(c is not None for c in shards)
    banned = {"lidar", *schema.VIEWS}
    assert all(set(c).isdisjoint(banned) for c in shards)


def test_speed_bins_of_10_kmh():
    names, counts = stats.speed_bins({"train": {"ego_speed_kmh": np.array([0, 9.9, 10, 65, -1])},
                                      "val": {"ego_speed_kmh": np.zeros(0)}})
    assert names == ["0-10", "10-20", "20-30", "30-40", "40-50", "50-60", "60-70"]
    assert counts == {"train": [3, 1, 0, 0, 0, 0, 1], "val": [0] * 7}


def test_largest_difference_between_splits():
    freq = {"junction": {"train": {"false": 80, "true": 20}, "val": {"false": 7, "true": 3}},
            "ahead_exists": {"train": {"false": 50, "true": 50}, "val": {"false": 5, "true": 5},
                             "test": {"false": 0, "true": 0}}}  # an empty split is left out
    d = stats.largest_difference(freq)
    assert d["field"] == "junction" and d["difference"] == pytest.approx(0.1)
    want = {"false": {"train": 0.8, "val": 0.7}, "true": {"train": 0.2, "val": 0.3}}
    assert d["shares"] == pytest.approx(want[d["class"]])
