"""What a dataset generation run records: `GenerateConfig`, a frozen dataclass with defaults
that work (the README's main job uses them as they are)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import sim.fields
from dataset.schema import VIEWS
from scenarios.runner import ROUTE_PEDESTRIANS, ROUTE_VEHICLES
from sim.fields import check_field_types, from_mapping
from sim.sensors.camera import RIG_TABLE, CameraSpec, rig
from sim.sensors.lidar import LidarSpec


@dataclass(frozen=True)
class GenerateConfig:
    """One generation run.

    resolution: camera (width, height) px; cameras: camera ids of the six-camera rig to record
    (sim.sensors.camera.RIG_TABLE); lidar: record the default 32-channel LiDAR; jpeg_quality:
    1..100 (lossy: the agent must see the same quality at inference); vehicles / pedestrians:
    background traffic per scenario; lead_m: the ego starts this far (m) before the trigger
    point along the route, at `start_speed_share` of its lane's speed limit (from rest where
    a scenario places it), so it arrives at driving speed; trigger_timeout_s: a
    scenario whose trigger the ego has not reached by then (simulated s) records nothing;
    record_s: the recording window after the trigger (s; cut at the next scenario's trigger
    point); record_lead_in: record the lead-in before the trigger too, from the run's start
    (its samples' timestamps are negative; with start_speed_share 0 these are the standing
    starts on an open road that a closed-loop agent meets at a route's start, and that the
    trigger windows alone never show); start_speed_random: each job's start speed share is
    drawn uniformly from [0, start_speed_share] (from its seed) instead; shard_mb: shards are
    closed once they hold this many MB; seed: the base of every job's seed (so a dataset is a
    function of its routes, this config and this seed).

    Who drives (on-policy data, DAgger): driver is a spec as `drivecot-eval --agent` takes
    (scenarios.driver_spec; driver_config its --agent-config file). "expert": the expert
    drives. Anything else drives while the expert steps in shadow on the same world and labels
    every sample (expert.shadow); with probability `beta` per 2-4 s segment the expert's
    control is applied instead. dagger_round numbers the round; the rows record driver,
    round, beta and whether the expert drove at that sample.
    """

    resolution: tuple[int, int] = (704, 384)
    cameras: tuple[str, ...] = VIEWS
    lidar: bool = True
    jpeg_quality: int = 90
    vehicles: int = ROUTE_VEHICLES
    pedestrians: int = ROUTE_PEDESTRIANS
    lead_m: float = 40.0
    start_speed_share: float = 0.8
    trigger_timeout_s: float = 60.0
    record_s: float = 20.0
    record_lead_in: bool = False
    start_speed_random: bool = False
    shard_mb: float = 256.0
    seed: int = 0
    driver: str = "expert"
    driver_config: str = ""
    beta: float = 0.0
    dagger_round: int = 0

    def __post_init__(self) -> None:
        check_field_types(self)  # a JSON "30" or "no" fails here, naming the field
        known = [r[0] for r in RIG_TABLE]
        for c in self.cameras:
            if c not in known:
                raise ValueError(f"GenerateConfig: camera {c!r} is not in the rig ({known})")
        if not self.cameras:
            raise ValueError("GenerateConfig: cameras must name at least one camera")
        if len(set(self.cameras)) != len(self.cameras):
            raise ValueError(f"GenerateConfig: cameras {self.cameras!r} repeat an id")
        w, h = self.resolution
        if not (w > 0 and h > 0):
            raise ValueError(f"GenerateConfig: resolution {self.resolution!r} must be two "
                             f"integers > 0 (width, height)")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"GenerateConfig: jpeg_quality {self.jpeg_quality!r} must be in "
                             f"1..100")
        if not 0.0 <= self.start_speed_share <= 1.0:
            raise ValueError(f"GenerateConfig: start_speed_share {self.start_speed_share!r} "
                             f"must be in [0, 1]")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"GenerateConfig: beta {self.beta!r} must be in [0, 1]")
        if not self.driver:
            raise ValueError("GenerateConfig: driver must name a driver (e.g. expert)")
        for name in ("lead_m", "trigger_timeout_s", "record_s", "shard_mb"):
            if not getattr(self, name) > 0:
                raise ValueError(f"GenerateConfig: {name} {getattr(self, name)!r} must be > 0")

    def camera_specs(self) -> tuple[CameraSpec, ...]:
        """The recorded cameras, in `cameras` order, at `resolution`."""
        by_id = {c.id: c for c in rig(*self.resolution)}
        return tuple(by_id[c] for c in self.cameras)

    def lidar_spec(self) -> LidarSpec | None:
        return LidarSpec() if self.lidar else None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> GenerateConfig:
        """Inverse of `to_dict`, through JSON or not (sim.fields.from_mapping: lists back to
        tuples; unknown keys and wrong types raise naming them)."""
        return from_mapping(cls, d)

    @classmethod
    def from_file(cls, path: str | Path) -> GenerateConfig:
        """A JSON file of GenerateConfig fields (any subset); errors name the file."""
        return sim.fields.from_file(cls, path)


def parse_resolution(text: str) -> tuple[int, int]:
    """"704x384" -> (704, 384); a clear error otherwise."""
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and int(w) > 0 and int(h) > 0):
        raise ValueError(f"--resolution {text!r} must be WIDTHxHEIGHT, e.g. 704x384")
    return int(w), int(h)


__all__ = ["GenerateConfig", "parse_resolution"]
