"""ClipDataset: items match the shards, clips stay inside their scenario, reduced decoding,
multi-worker DataLoader, plain pyarrow access, clear errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from torch.utils.data import DataLoader

from dataset.reader import ClipDataset, decode_jpeg, reduced_flag
from dataset.record import encode_jpeg
from tests.dataset.gen_helpers import TINY


def _split_table(out, split):
    manifest = json.loads((out / "meta/manifest.json").read_text())
    import pyarrow as pa

    return pa.concat_tables(pq.read_table(out / s["path"]) for s in manifest["shards"]
                            if s["split"] == split)


def test_item_matches_the_shard_row(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train")
    table = _split_table(out, "train")
    assert len(ds) == table.num_rows
    i = len(ds) - 1
    item = ds[i]
    w, h = TINY.resolution
    assert item["images"].shape == (2, 3, 3, h, w) and item["images"].dtype == torch.uint8
    row = table.slice(i, 1).to_pylist()[0]
    assert item["index"].item() == row["index"]
    assert item["final_decision"].item() == row["final_decision"]
    assert item["light_hazard"].item() == int(row["light_hazard"])
    assert item["ego_speed_kmh"].item() == pytest.approx(row["ego_speed_kmh"])
    assert np.allclose(item["waypoints"].numpy(), np.array(row["waypoints"]))
    for name in ("target_point", "near_point"):
        assert np.allclose(item[name].numpy(), np.array(row[name]))
    current = decode_jpeg(row["CAM_BACK"])
    assert torch.equal(item["images"][1, -1], torch.from_numpy(current))


def test_clips_stay_in_their_scenario(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train", frames=3)
    ep, fr = ds.labels["episode_index"], ds.labels["frame_index"]
    for i in range(len(ds)):
        rows = ds.clip_rows(i)
        assert rows[-1] == i and np.all(ep[rows] == ep[i]) and np.all(np.diff(rows) >= 0)
        assert rows[0] == max(i - 2, i - fr[i])
    first = int(np.flatnonzero(fr == 0)[0])
    clip = ds[first]["images"]
    assert torch.equal(clip[:, 0], clip[:, 2])  # the first frame repeated


def test_reduced_decoding_matches_size():
    im = np.zeros((384, 704, 3), np.uint8)
    im[:, 352:] = (255, 0, 0)
    data = encode_jpeg(im, 95)
    assert reduced_flag((704, 384), (176, 96)) == cv2.IMREAD_REDUCED_COLOR_4
    assert reduced_flag((704, 384), (224, 128)) == cv2.IMREAD_REDUCED_COLOR_2
    assert reduced_flag((704, 384), (800, 100)) == cv2.IMREAD_COLOR
    small = decode_jpeg(data, reduced_flag((704, 384), (176, 96)), (176, 96))
    odd = decode_jpeg(data, cv2.IMREAD_COLOR, (200, 100))
    assert small.shape == (3, 96, 176) and odd.shape == (3, 100, 200)
    assert small[0, 50, 170] > 200 and small[0, 50, 5] < 30  # red on the right, RGB order


def test_dataloader_with_workers_sees_every_row_once(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train", size=(32, 16), lidar=False)
    seen = []
    for batch in DataLoader(ds, batch_size=3, num_workers=2, shuffle=True,
                            generator=torch.Generator().manual_seed(0)):
        assert batch["images"].shape[1:] == (2, 3, 3, 16, 32)
        seen += batch["index"].tolist()
    assert sorted(seen) == sorted(ds.labels["index"].tolist())


def test_lidar_of_the_current_frame(tiny):
    out, _ = tiny
    ds = ClipDataset(out, "train", lidar=True)
    pts = ds[0]["lidar"]
    assert pts.ndim == 2 and pts.shape[1] == 4 and len(pts) > 100


def test_errors_name_the_problem(tiny, tmp_path):
    out, _ = tiny
    with pytest.raises(ValueError, match="camera 'CAM_FRONT_LEFT' is not in the dataset"):
        ClipDataset(out, "train", cameras=("CAM_FRONT_LEFT",))
    with pytest.raises(ValueError, match="no shard of split 'eval'"):
        ClipDataset(out, "eval")
    with pytest.raises(FileNotFoundError, match="not a complete dataset"):
        ClipDataset(tmp_path, "train")


def test_preloaded_items_equal_decoded_ones(tiny):
    out, _ = tiny
    lazy = ClipDataset(out, "train", size=(32, 16))
    eager = ClipDataset(out, "train", size=(32, 16), preload=True)
    for i in (0, len(lazy) // 2, len(lazy) - 1):
        assert torch.equal(lazy[i]["images"], eager[i]["images"])
        assert lazy[i]["images"].shape == (2, 3, 3, 16, 32)


def _copy(out, tmp_path):
    import shutil

    dst = tmp_path / "copy"
    shutil.copytree(out, dst)
    manifest = json.loads((dst / "meta/manifest.json").read_text())
    return dst, dst / next(s["path"] for s in manifest["shards"] if s["split"] == "train")


def test_a_truncated_shard_fails_at_construction_naming_it(tiny, tmp_path):
    root, shard = _copy(tiny[0], tmp_path)
    shard.write_bytes(shard.read_bytes()[:-100])
    with pytest.raises(ValueError, match=f"{shard}: .* truncated"):
        ClipDataset(root, "train")


def test_flipped_bytes_in_a_shard_fail_on_read_naming_it(tiny, tmp_path):
    root, shard = _copy(tiny[0], tmp_path)
    data = bytearray(shard.read_bytes())
    mid = len(data) // 2  # inside the camera / LiDAR pages
    data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    shard.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=f"{shard}: SHA-256 .* the shard is damaged"):
        ClipDataset(root, "train", lidar=True)
    with pytest.raises(ValueError, match=f"{shard}: corrupt shard"):  # unverified: on read
        ds = ClipDataset(root, "train", lidar=True, verify=False)
        for i in range(len(ds)):
            ds[i]


def test_a_dataset_of_another_schema_version_is_refused_naming_it(tiny, tmp_path):
    """A dataset recorded before near_point (schema 1) would fail deep in pyarrow on the
    missing column; it is refused at construction, naming the file, field and value."""
    root, _ = _copy(tiny[0], tmp_path)
    info = root / "meta/info.json"
    info.write_text(json.dumps(json.loads(info.read_text()) | {"schema_version":
                                                               "drivecot.dataset/1"}))
    with pytest.raises(ValueError, match=f"{info}: schema_version 'drivecot.dataset/1'"):
        ClipDataset(root, "train")
