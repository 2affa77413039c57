"""The dataset's row schema: one row per 2 Hz sample, its Arrow types and the feature table
that `meta/info.json` stores (dtype, shape, class names).

Columns (P: perceived actors in that row, N: LiDAR returns in that row):
  ids         scenario_id str, episode_index i32 (the scenario's index in meta/scenarios.parquet),
              frame_index i32 (sample index inside the scenario), index i64 (global row index
              over the whole dataset), timestamp f32 (s since the scenario's trigger;
              negative in a recorded lead-in), sim_time f32 (s since the world reset)
  cameras     one binary column per camera id (CAM_FRONT, ...): JPEG bytes, RGB, at the
              dataset's resolution and JPEG quality (lossy: match the quality at inference)
  lidar       list<fixed_size_list<f32, 4>> (N, 4): x, y, z m in the sensor frame, intensity
  ego         ego_x_m, ego_y_m, ego_heading_rad f32 (world frame); throttle, steer, brake f32
              (the control applied: the expert's unless another driver drove)
  origin      driver str (the spec of who drove: "expert" or e.g. "ckpt:RUN/best.pt"),
              dagger_round i16, beta f32, expert_drove bool (the expert's control was applied
              at this sample; always true when the driver is the expert)
  CoT         every field of `expert.cot.CoT` (enums as i8 with names in the features, flags
              as bool, numbers f32 in their units, inf kept where the CoT has it),
              waypoints fixed_size_list (10, 2) f32 m, target_point and near_point (2,) f32 m
              in the ego frame (x forward, y right)
  text        text_light, text_stop_sign, text_collision, text_junction, text_ahead,
              text_decision: one sentence each (`dataset.text`)
  perception  perception_kind list<i8> (P,), perception_position (P, 2) f32 m,
              perception_size (P, 3) f32 m (length, width, height), perception_yaw (P,) f32 rad,
              perception_speed (P,) f32 m/s, all in the ego frame
"""

from __future__ import annotations

from collections.abc import Sequence

import pyarrow as pa

from expert.cot import AheadDecision, CollisionActor, FinalDecision, PathClass
from sim.types import ActorKind, LightState, RoadOption

SCHEMA_VERSION = "drivecot.dataset/2"  # 2: near_point
SAMPLE_HZ = 2.0
VIEWS: tuple[str, ...] = ("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_BACK_LEFT",
                          "CAM_BACK", "CAM_BACK_RIGHT")
"""The default camera columns, in the order the agent stacks views."""

ENUMS: dict[str, type] = {"light_state": LightState, "collision_actor": CollisionActor,
                          "command": RoadOption, "ahead_decision": AheadDecision,
                          "final_decision": FinalDecision, "path_class": PathClass}
FLAGS: tuple[str, ...] = ("light_hazard", "stop_sign_hazard", "collision_hazard", "junction",
                          "ahead_exists")
NUMBERS: tuple[str, ...] = ("junction_distance_m", "ego_speed_kmh", "speed_limit_kmh",
                            "target_speed_kmh", "ahead_distance_m", "ahead_speed_kmh",
                            "ahead_rel_speed_kmh", "ahead_ttc_s")
POINTS: tuple[str, ...] = ("target_point", "near_point")
"""The route points of a row, (2,) m in the ego frame each."""
TEXT: tuple[str, ...] = ("text_light", "text_stop_sign", "text_collision", "text_junction",
                         "text_ahead", "text_decision")
CLASS_FIELDS: tuple[str, ...] = FLAGS + tuple(ENUMS)
"""The classification fields of the CoT (what splits are balanced on and stats count)."""

_F32 = pa.float32()


def _vec(n: int) -> pa.DataType:
    return pa.list_(_F32, n)


def row_schema(cameras: Sequence[str] = VIEWS, lidar: bool = True) -> pa.Schema:
    """The Arrow schema of a shard row with these camera columns, and LiDAR when `lidar`."""
    fields: list[pa.Field] = [
        pa.field("scenario_id", pa.string()), pa.field("episode_index", pa.int32()),
        pa.field("frame_index", pa.int32()), pa.field("index", pa.int64()),
        pa.field("timestamp", _F32), pa.field("sim_time", _F32)]
    fields += [pa.field(c, pa.binary()) for c in cameras]
    if lidar:
        fields.append(pa.field("lidar", pa.list_(_vec(4))))
    fields += [pa.field(n, _F32) for n in ("ego_x_m", "ego_y_m", "ego_heading_rad",
                                           "throttle", "steer", "brake")]
    fields += [pa.field("driver", pa.string()), pa.field("dagger_round", pa.int16()),
               pa.field("beta", _F32), pa.field("expert_drove", pa.bool_())]
    fields += [pa.field(n, pa.bool_()) for n in FLAGS]
    fields += [pa.field(n, pa.int8()) for n in ENUMS]
    fields.append(pa.field("collision_actor_id", pa.int64()))
    fields += [pa.field(n, _F32) for n in NUMBERS]
    fields += [pa.field("waypoints", pa.list_(_vec(2), 10))]
    fields += [pa.field(n, _vec(2)) for n in POINTS]
    fields += [pa.field(n, pa.string()) for n in TEXT]
    fields += [pa.field("perception_kind", pa.list_(pa.int8())),
               pa.field("perception_position", pa.list_(_vec(2))),
               pa.field("perception_size", pa.list_(_vec(3))),
               pa.field("perception_yaw", pa.list_(_F32)),
               pa.field("perception_speed", pa.list_(_F32))]
    return pa.schema(fields)


def _shape(t: pa.DataType) -> list[int | None]:
    """Shape of one cell: fixed sizes as ints, variable lengths as None."""
    if pa.types.is_fixed_size_list(t):
        return [t.list_size, *_shape(t.value_type)]
    if pa.types.is_list(t):
        return [None, *_shape(t.value_type)]
    return []


def _leaf(t: pa.DataType) -> pa.DataType:
    return _leaf(t.value_type) if pa.types.is_list(t) or pa.types.is_fixed_size_list(t) else t


def features(schema: pa.Schema) -> dict[str, dict]:
    """The feature table of `meta/info.json`: column -> {"dtype", "shape"} (and "names" for
    enums, class index -> name; "format": "jpeg" for camera columns)."""
    out: dict[str, dict] = {}
    for f in schema:
        d: dict = {"dtype": str(_leaf(f.type)), "shape": _shape(f.type)}
        if pa.types.is_binary(f.type):
            d = {"dtype": "image", "format": "jpeg", "shape": []}
        if f.name in ENUMS:
            d["names"] = {int(e): e.name.lower() for e in ENUMS[f.name]}
        if f.name == "perception_kind":
            d["names"] = {int(e): e.name.lower() for e in ActorKind}
        out[f.name] = d
    return out


def cameras_of(schema: pa.Schema) -> list[str]:
    """The camera columns of a shard schema (its binary columns), in schema order."""
    return [f.name for f in schema if pa.types.is_binary(f.type)]


__all__ = ["CLASS_FIELDS", "ENUMS", "FLAGS", "NUMBERS", "POINTS", "SAMPLE_HZ", "SCHEMA_VERSION",
           "TEXT", "VIEWS", "cameras_of", "features", "row_schema"]
