"""Recording samples while a scenario runs: `SampleRecorder` is the route runner's step hook
(scenarios.runner `on_step`); it renders the sensors at 2 Hz inside the scenario's recording
window (and in the lead-in before it with `GenerateConfig.record_lead_in`) and keeps one row
per sample (dataset.schema), then `table()` gives the Arrow table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
import pyarrow as pa

from dataset.config import GenerateConfig
from dataset.schema import ENUMS, FLAGS, NUMBERS, POINTS, SAMPLE_HZ, TEXT, row_schema
from dataset.text import annotate
from expert.cot import CoT
from sim.sensors.suite import SensorSuite

RECORDED = "recorded"  # the window ran to its end (record_s or the next trigger point)
TRIGGER_TIMEOUT = "trigger_timeout"  # the ego never reached the trigger in time
LEFT_OUT = "left_out"  # the scenario could not be placed in the world


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes (cv2, so BGR order on the way in)."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def nested(arrays: Sequence[np.ndarray], width: int) -> pa.ListArray:
    """Rows of (n_i, width) float arrays -> list<fixed_size_list<float32, width>>."""
    lengths = np.array([len(a) for a in arrays], np.int32)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32)
    flat = (np.concatenate([np.asarray(a, np.float32).reshape(-1, width) for a in arrays])
            if arrays else np.zeros((0, width), np.float32))
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat.reshape(-1), pa.float32()), width)
    return pa.ListArray.from_arrays(pa.array(offsets), inner)


class SampleRecorder:
    """The step hook of one scenario's run: returns True (end the run) once the recording
    window is over. Status afterwards in `status` (RECORDED / TRIGGER_TIMEOUT / LEFT_OUT, or
    "" while running: the run then ended for another reason, the runner's termination).

    scenario: the scenario being recorded; next_trigger_arc_m: route arc length (m) of the
    next scenario's trigger point on the same route (the window ends there), inf when none;
    seed: the job's seed (rain streaks and text phrasings draw from streams of it).
    """

    def __init__(self, cfg: GenerateConfig, scenario, next_trigger_arc_m: float, seed: int):
        self.cfg = cfg
        self.scenario = scenario
        self.next_trigger_arc_m = float(next_trigger_arc_m)
        self.suite = SensorSuite(cfg.camera_specs(), cfg.lidar_spec())
        self.sensor_rng = np.random.default_rng([seed, 1])
        self.text_rng = np.random.default_rng([seed, 2])
        self.status = ""
        self.rows: list[dict] = []
        self._every = None  # ticks between samples, set from the world's dt

    def __call__(self, world, driver, scenarios, control: tuple[float, float, float]) -> bool:
        sc = self.scenario
        if sc not in scenarios:
            self.status = LEFT_OUT
            return True
        if self._every is None:
            self._every = round(1.0 / (SAMPLE_HZ * world.dt))
        tick = round(world.t / world.dt)  # (the lead-in's samples keep one cadence from it)
        if sc.t_trigger is None:
            if world.t >= self.cfg.trigger_timeout_s:
                self.status = TRIGGER_TIMEOUT
                self.rows.clear()  # (a lead-in without its scenario is not kept)
                return True
            if self.cfg.record_lead_in and tick % self._every == 0:
                self.rows.append(self._sample(world, driver, control, math.nan))
            return False
        if self.rows and math.isnan(self.rows[0]["timestamp"]):  # the lead-in's, now known
            for r in self.rows:
                r["timestamp"] = r["sim_time"] - float(sc.t_trigger)
        k = round((world.t - sc.t_trigger) / world.dt)
        if k * world.dt >= self.cfg.record_s - 1e-9 or sc.ego_arc >= self.next_trigger_arc_m:
            self.status = RECORDED
            return True
        if (tick if self.cfg.record_lead_in else k) % self._every == 0:
            self.rows.append(self._sample(world, driver, control,
                                          float(world.t - sc.t_trigger)))
        return False

    def _sample(self, world, driver, control: tuple[float, float, float],
                timestamp: float) -> dict:
        """One row: the sensors now, the driver's `last_cot` (the expert's, in shadow too)."""
        cot: CoT = driver.last_cot
        obs = self.suite.observe(world, self.sensor_rng)
        row: dict = {c.id: encode_jpeg(obs[c.id], self.cfg.jpeg_quality)
                     for c in self.suite.cameras}
        if self.suite.lidar is not None:
            lid = self.suite.lidar.id
            row["lidar"] = obs[lid][: int(obs[f"{lid}_count"])]
        row.update(frame_index=len(self.rows), timestamp=timestamp, sim_time=float(world.t),
                   ego_x_m=world.ego.x, ego_y_m=world.ego.y, ego_heading_rad=world.ego.heading,
                   throttle=control[0], steer=control[1], brake=control[2],
                   driver=self.cfg.driver, dagger_round=self.cfg.dagger_round,
                   beta=self.cfg.beta, expert_drove=bool(getattr(driver, "expert_drove", True)),
                   collision_actor_id=int(cot.collision_actor_id),
                   waypoints=np.asarray(cot.waypoints, np.float32).reshape(10, 2),
                   target_point=np.asarray(cot.target_point, np.float32).reshape(2),
                   near_point=np.asarray(cot.near_point, np.float32).reshape(2),
                   perception_kind=np.asarray(cot.perception_kind, np.int8),
                   perception_position=cot.perception_position,
                   perception_size=cot.perception_size,
                   perception_yaw=np.asarray(cot.perception_yaw, np.float32),
                   perception_speed=np.asarray(cot.perception_speed, np.float32))
        row.update({n: bool(getattr(cot, n)) for n in FLAGS})
        row.update({n: int(getattr(cot, n)) for n in ENUMS})
        row.update({n: float(getattr(cot, n)) for n in NUMBERS})
        row.update(annotate(cot, self.text_rng))
        return row

    def table(self, scenario_id: str, episode_index: int) -> pa.Table:
        """The recorded rows as a table of `row_schema` (global `index` still -1: the shard
        packer numbers rows once the dataset's order is known)."""
        schema = row_schema(self.cfg.cameras, self.cfg.lidar)
        rows, n = self.rows, len(self.rows)
        cols: dict[str, pa.Array] = {
            "scenario_id": pa.array([scenario_id] * n, pa.string()),
            "episode_index": pa.array(np.full(n, episode_index, np.int32)),
            "index": pa.array(np.full(n, -1, np.int64))}
        for f in schema:
            if f.name in cols:
                continue
            vals = [r[f.name] for r in rows]
            if f.name in ("lidar", "perception_position", "perception_size"):
                cols[f.name] = nested(vals, f.type.value_type.list_size)
            elif f.name == "waypoints":
                flat = pa.array(np.asarray(vals, np.float32).reshape(-1), pa.float32())
                cols[f.name] = pa.FixedSizeListArray.from_arrays(
                    pa.FixedSizeListArray.from_arrays(flat, 2), 10)
            elif f.name in POINTS:
                flat = pa.array(np.asarray(vals, np.float32).reshape(-1), pa.float32())
                cols[f.name] = pa.FixedSizeListArray.from_arrays(flat, 2)
            elif f.name in TEXT or pa.types.is_binary(f.type):
                cols[f.name] = pa.array(vals, f.type)
            elif pa.types.is_list(f.type):
                cols[f.name] = pa.array([np.asarray(v).tolist() for v in vals], f.type)
            else:
                cols[f.name] = pa.array(np.asarray(vals, f.type.to_pandas_dtype()), f.type)
        return pa.table([cols[f.name] for f in schema], schema=schema)


__all__ = ["LEFT_OUT", "RECORDED", "TRIGGER_TIMEOUT", "SampleRecorder", "encode_jpeg", "nested"]
