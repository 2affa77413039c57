"""Shared builders for the dataset tests: CoT records and a tiny synthetic dataset folder in the
layout the generator writes (meta/info.json, meta/scenarios.parquet, meta/manifest.json,
data/<split>/shard-NNNNN.parquet)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dataset import schema
from dataset.text import annotate
from expert.cot import AheadDecision, CollisionActor, CoT, FinalDecision, PathClass, decide
from sim.sensors.camera import CameraSpec
from sim.sensors.lidar import LidarSpec
from sim.types import LightState, RoadOption

SPLITS = {"train": 3, "val": 1, "test": 1}
"""Scenarios per split of the default synthetic dataset."""
CAMERAS = ("CAM_FRONT", "CAM_BACK")
WIDTH, HEIGHT = 32, 24  # px of the synthetic camera images
SCENARIO_TYPES = ("ControlLoss", "SignalizedJunctionLeftTurn", "Accident")
WEATHERS = ("ClearNoon", "WetCloudySunset", "HardRainNight")
TIMES = ("day", "sunset", "night")
SCENARIOS_SCHEMA = pa.schema([
    ("scenario_id", pa.string()), ("episode_index", pa.int32()), ("type", pa.string()),
    ("name", pa.string()), ("route_id", pa.string()), ("route_set", pa.string()),
    ("town", pa.string()), ("map", pa.string()), ("map_seed", pa.int32()),
    ("weather", pa.string()), ("time_of_day", pa.string()), ("seed", pa.int64()),
    ("frames", pa.int32()), ("split", pa.string()), ("termination", pa.string())])


def make_cot(**kw) -> CoT:
    """A CoT (no hazard, no ahead vehicle, far from junctions, 40 km/h in a 50 km/h zone by
    default) with `kw` replaced and the final decision and target speed set by `decide`."""
    c = CoT(light_hazard=False, light_state=LightState.NONE, stop_sign_hazard=False,
            collision_hazard=False, collision_actor=CollisionActor.NONE, collision_actor_id=-1,
            junction=False, junction_distance_m=math.inf, command=RoadOption.LANEFOLLOW,
            ahead_exists=False, ahead_decision=AheadDecision.SPEED_LIMIT,
            final_decision=FinalDecision.SPEED_LIMIT, path_class=PathClass.STRAIGHT,
            ego_speed_kmh=40.0, speed_limit_kmh=50.0, target_speed_kmh=0.0,
            ahead_distance_m=math.inf, ahead_speed_kmh=0.0, ahead_rel_speed_kmh=0.0,
            ahead_ttc_s=math.inf, waypoints=np.zeros((10, 2)), target_point=np.zeros(2),
            near_point=np.zeros(2))
    c = replace(c, **kw)
    final, target = decide(c)
    return replace(c, final_decision=final, target_speed_kmh=target)


def random_cot(rng: np.random.Generator) -> CoT:
    """A CoT with random classification fields and numbers (speeds 0-90 km/h)."""
    ahead = bool(rng.random() < 0.5)
    p = int(rng.integers(0, 3))
    return make_cot(
        light_hazard=bool(rng.random() < 0.2), light_state=LightState(int(rng.integers(4))),
        stop_sign_hazard=bool(rng.random() < 0.1), collision_hazard=bool(rng.random() < 0.1),
        collision_actor=CollisionActor(int(rng.integers(4))),
        junction=bool(rng.random() < 0.3), junction_distance_m=float(rng.uniform(0, 50)),
        command=RoadOption(int(rng.choice([1, 2, 3, 4]))), ahead_exists=ahead,
        ahead_decision=AheadDecision(int(rng.integers(5))) if ahead else AheadDecision(0),
        path_class=PathClass(int(rng.integers(3))), ego_speed_kmh=float(rng.uniform(0, 90)),
        ahead_distance_m=float(rng.uniform(2, 50)) if ahead else math.inf,
        ahead_speed_kmh=float(rng.uniform(0, 60)) if ahead else 0.0,
        waypoints=rng.normal(size=(10, 2)), target_point=rng.normal(size=2),
        near_point=rng.normal(size=2),
        perception_kind=rng.integers(0, 3, p), perception_position=rng.normal(size=(p, 2)),
        perception_size=rng.uniform(1, 4, (p, 3)), perception_yaw=rng.normal(size=p),
        perception_speed=rng.uniform(0, 10, p))


def jpeg(rng: np.random.Generator, width: int = WIDTH, height: int = HEIGHT) -> bytes:
    """A random RGB image of that size as JPEG bytes."""
    ok, buf = cv2.imencode(".jpg", rng.integers(0, 255, (height, width, 3), np.uint8))
    assert ok
    return buf.tobytes()


def cot_row(cot: CoT, rng: np.random.Generator) -> dict:
    """The CoT, text and perception columns of one shard row."""
    row: dict = {n: bool(getattr(cot, n)) for n in schema.FLAGS}
    row |= {n: int(getattr(cot, n)) for n in schema.ENUMS}
    row |= {n: float(getattr(cot, n)) for n in schema.NUMBERS}
    row |= {"collision_actor_id": cot.collision_actor_id, "waypoints": cot.waypoints.tolist(),
            "target_point": cot.target_point.tolist(), "near_point": cot.near_point.tolist(),
            **annotate(cot, rng)}
    row |= {f"perception_{n}": getattr(cot, f"perception_{n}").tolist()
            for n in ("kind", "position", "size", "yaw", "speed")}
    return row


def shard_entry(root: Path, rel: str, split: str, scenarios: list[str]) -> dict:
    """The manifest entry of the shard file at `root / rel`, from its bytes and metadata."""
    data = (root / rel).read_bytes()
    return {"path": rel, "split": split, "rows": pq.ParquetFile(root / rel).metadata.num_rows,
            "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest(),
            "scenarios": scenarios}


def resign(root: Path, rel: str) -> None:
    """Update the manifest entry of shard `rel` (bytes, sha256, rows) to the file as it is now,
    so that only the deeper checks see what a test changed in it."""
    path = root / "meta" / "manifest.json"
    manifest = json.loads(path.read_text())
    for i, e in enumerate(manifest["shards"]):
        if e["path"] == rel:
            manifest["shards"][i] = shard_entry(root, rel, e["split"], e["scenarios"])
    path.write_text(json.dumps(manifest))


def write_dataset(root: Path, splits: dict[str, int] = SPLITS, frames: int = 4,
                  cameras: tuple[str, ...] = CAMERAS, lidar: bool = True,
                  scenarios_per_shard: int = 2, seed: int = 0) -> Path:
    """Write a synthetic dataset with `splits[name]` scenarios of `frames` rows in each split,
    `scenarios_per_shard` scenarios per shard, random CoT rows and JPEGs. Returns `root`."""
    rng = np.random.default_rng(seed)
    sch = schema.row_schema(cameras, lidar)
    meta, shards, scen_rows = root / "meta", [], []
    meta.mkdir(parents=True)
    index = 0
    for split, n in splits.items():
        ids = [f"{split}-{k:04d}" for k in range(n)]
        for s, start in enumerate(range(0, n, scenarios_per_shard)):
            rows = []
            for sid in ids[start:start + scenarios_per_shard]:
                episode = len(scen_rows)
                scen_rows.append({
                    "scenario_id": sid, "episode_index": episode,
                    "type": SCENARIO_TYPES[episode % 3], "name": f"{sid}_0", "route_id": "0",
                    "route_set": "devtest", "town": "urban", "map": "urban", "map_seed": 1,
                    "weather": WEATHERS[episode % 3], "time_of_day": TIMES[(episode // 2) % 3],
                    "seed": episode, "frames": frames, "split": split,
                    "termination": "timeout"})
                for f in range(frames):
                    row = {"scenario_id": sid, "episode_index": episode, "frame_index": f,
                           "index": index, "timestamp": f / 2.0, "sim_time": 3.0 + f / 2.0}
                    row |= {c: jpeg(rng) for c in cameras}
                    if lidar:
                        row["lidar"] = rng.normal(size=(int(rng.integers(0, 5)), 4)).tolist()
                    row |= dict(zip(("ego_x_m", "ego_y_m", "ego_heading_rad", "throttle",
                                     "steer", "brake"), rng.random(6).tolist(), strict=True))
                    rows.append(row | cot_row(random_cot(rng), rng))
                    index += 1
            rel = f"data/{split}/shard-{s:05d}.parquet"
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.Table.from_pylist(rows, schema=sch), root / rel, row_group_size=3)
            shards.append(shard_entry(root, rel, split, ids[start:start + scenarios_per_shard]))
    pq.write_table(pa.Table.from_pylist(scen_rows, schema=SCENARIOS_SCHEMA),
                   meta / "scenarios.parquet")
    cams = {}
    for c in cameras:
        spec = CameraSpec(c, 0.0, 0.0, 1.6, width=WIDTH, height=HEIGHT)
        cams[c] = {"width": WIDTH, "height": HEIGHT, "fov": spec.fov,
                   "K": spec.intrinsics().tolist(), "cam_to_ego": spec.cam_to_ego().tolist()}
    info = {"schema_version": schema.SCHEMA_VERSION, "fps": 2, "sim_fps": 20,
            "jpeg_quality": 95, "cameras": cams,
            "lidar": dataclasses.asdict(LidarSpec()) if lidar else None,
            "features": schema.features(sch),
            "splits": {s: [r["scenario_id"] for r in scen_rows if r["split"] == s]
                       for s in splits},
            "total_rows": index, "total_scenarios": len(scen_rows), "split_report": {},
            "generator": {"name": "tests.dataset.helpers"}}
    (meta / "info.json").write_text(json.dumps(info))
    (meta / "manifest.json").write_text(json.dumps(
        {"schema_version": schema.SCHEMA_VERSION, "total_rows": index, "shards": shards}))
    return root
