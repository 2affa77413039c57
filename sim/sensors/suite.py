"""A sensor suite for the gymnasium env: which cameras, LiDAR and BEV to observe, their spaces,
and one observation of a world.

Config (the env's `sensors` key; every key optional):

    {"cameras": "default" | [{"id": ..., "x": ..., "y": ..., "z": ..., "roll": ..., "pitch": ...,
                              "yaw": ..., "fov": ..., "width": ..., "height": ...}, ...],
     "camera_size": [704, 384], "lidar": False | True | {LidarSpec fields},
     "depth": False, "semantic": False, "bev": False, "bev_size": 256, "bev_m_per_px": 0.25}

"default" is the six-camera rig (`sim.sensors.camera.rig`) at `camera_size` (width, height px),
which is also the size of listed cameras that give none. Observation keys: "<camera id>" RGB
(H, W, 3) uint8, "<camera id>_depth" float32 m (H, W) and "<camera id>_semantic" uint8 class ids
(H, W) when asked; "<lidar id>" (max_points, 4) float32 x, y, z m (sensor frame), intensity,
zero-padded after the first "<lidar id>_count" rows (max_points = channels x columns, one return
per ray at most); "bev" the top-down RGB (bev_size, bev_size, 3) uint8, north up, ego centred.
Images follow the world's weather (`World.weather`); rain streaks come from the rng given.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from sim.sensors.camera import CameraSpec, rig
from sim.sensors.lidar import LidarSpec, scan_world
from sim.sensors.raster import SKY_DEPTH_M, render_rig
from sim.sensors.scene import Scene
from sim.sensors.semantic import SemanticClass
from sim.topdown import TopDownRenderer, View

KEYS = ("cameras", "camera_size", "lidar", "depth", "semantic", "bev", "bev_size",
        "bev_m_per_px")


def _fail(key: str, value: Any, why: str) -> ValueError:
    return ValueError(f"sensors config: {key!r} = {value!r} {why}")


def _known(kind: str, d: dict, names: set[str]) -> None:
    for k, v in d.items():
        if k not in names:
            raise ValueError(f"sensors config: unknown {kind} key {k!r} (value {v!r}); known: "
                             f"{sorted(names)}")


@dataclass(frozen=True)
class SensorSuite:
    """The sensors an env observes: cameras, an optional LiDAR, depth / semantic images of
    every camera, and an optional BEV of bev_size x bev_size px at bev_m_per_px m per px."""

    cameras: tuple[CameraSpec, ...]
    lidar: LidarSpec | None = None
    depth: bool = False
    semantic: bool = False
    bev: bool = False
    bev_size: int = 256
    bev_m_per_px: float = 0.25

    @classmethod
    def from_config(cls, d: dict[str, Any]) -> SensorSuite:
        """Build from the env's `sensors` dict (module docstring); bad keys or values raise
        ValueError naming them."""
        if not isinstance(d, dict):
            raise _fail("sensors", d, "must be a dict")
        _known("sensors", d, set(KEYS))
        size = d.get("camera_size", (704, 384))
        if not (isinstance(size, list | tuple) and len(size) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
            raise _fail("camera_size", size, "must be [width, height], integers > 0")
        w, h = int(size[0]), int(size[1])
        cams = d.get("cameras", "default")
        if cams == "default":
            cameras = rig(w, h)
        elif isinstance(cams, list | tuple) and all(isinstance(c, dict) for c in cams):
            names = {f.name for f in dataclasses.fields(CameraSpec)}
            for c in cams:
                _known("camera", c, names)
            cameras = tuple(CameraSpec(**{"width": w, "height": h, **c}) for c in cams)
        else:
            raise _fail("cameras", cams, 'must be "default" or a list of camera dicts')
        lidar_cfg = d.get("lidar", False)
        if isinstance(lidar_cfg, dict):
            _known("lidar", lidar_cfg, {f.name for f in dataclasses.fields(LidarSpec)})
            lidar: LidarSpec | None = LidarSpec(**lidar_cfg)
        elif isinstance(lidar_cfg, bool):
            lidar = LidarSpec() if lidar_cfg else None
        else:
            raise _fail("lidar", lidar_cfg, "must be true / false or a dict of LidarSpec fields")
        for key in ("depth", "semantic", "bev"):
            if not isinstance(d.get(key, False), bool):
                raise _fail(key, d[key], "must be true or false")
        bev_size, bev_m = d.get("bev_size", 256), d.get("bev_m_per_px", 0.25)
        if not isinstance(bev_size, int) or isinstance(bev_size, bool) or bev_size < 16:
            raise _fail("bev_size", bev_size, "must be an integer >= 16")
        if not isinstance(bev_m, int | float) or isinstance(bev_m, bool) or bev_m <= 0:
            raise _fail("bev_m_per_px", bev_m, "must be a number > 0")
        ids = [c.id for c in cameras] + ([lidar.id] if lidar else [])
        if len(set(ids)) != len(ids) or {"ego", "bev"} & set(ids):
            raise _fail("cameras", ids, "ids must be unique and not 'ego' or 'bev'")
        return cls(cameras, lidar, d.get("depth", False), d.get("semantic", False),
                   d.get("bev", False), bev_size, float(bev_m))

    @property
    def lidar_max_points(self) -> int:
        """Rows of the LiDAR observation: one return per ray at most."""
        return self.lidar.channels * self.lidar.columns if self.lidar else 0

    def spaces(self) -> dict[str, gym.spaces.Space]:
        """The observation spaces of the sensors, by key (see the module docstring)."""
        out: dict[str, gym.spaces.Space] = {}
        for c in self.cameras:
            out[c.id] = gym.spaces.Box(0, 255, (c.height, c.width, 3), np.uint8)
            if self.depth:
                out[f"{c.id}_depth"] = gym.spaces.Box(0.0, SKY_DEPTH_M, (c.height, c.width),
                                                      np.float32)
            if self.semantic:
                out[f"{c.id}_semantic"] = gym.spaces.Box(0, max(SemanticClass),
                                                         (c.height, c.width), np.uint8)
        if self.lidar:
            r, n = self.lidar.range_m, self.lidar_max_points
            lo = np.tile(np.array([-r, -r, -r, 0.0], np.float32), (n, 1))
            hi = np.tile(np.array([r, r, r, 1.0], np.float32), (n, 1))
            out[self.lidar.id] = gym.spaces.Box(lo, hi, dtype=np.float32)
            out[f"{self.lidar.id}_count"] = gym.spaces.Box(0, n, (), np.int64)
        if self.bev:
            out["bev"] = gym.spaces.Box(0, 255, (self.bev_size, self.bev_size, 3), np.uint8)
        return out

    def observe(self, world, rng: np.random.Generator,
                bev_renderer: TopDownRenderer | None = None) -> dict[str, np.ndarray]:
        """One observation of `world` (a `sim.world.World`) under its weather; `bev_renderer`
        (for `world.map`, needed when `bev`) is reused between calls by the caller."""
        out: dict[str, np.ndarray] = {}
        if self.cameras:
            images = render_rig(Scene.from_world(world), self.cameras, world.weather, rng,
                                depth=self.depth, semantic=self.semantic)
            for cid, im in images.items():
                out[cid] = im.rgb
                if self.depth:
                    out[f"{cid}_depth"] = im.depth
                if self.semantic:
                    out[f"{cid}_semantic"] = im.semantic
        if self.lidar:
            pts = scan_world(world, self.lidar)
            r = np.float32(self.lidar.range_m)
            buf = np.zeros((self.lidar_max_points, 4), np.float32)
            buf[: len(pts)] = pts
            np.clip(buf[:, :3], -r, r, out=buf[:, :3])
            out[self.lidar.id] = buf
            out[f"{self.lidar.id}_count"] = np.array(len(pts), np.int64)
        if self.bev:
            if bev_renderer is None:
                raise ValueError("SensorSuite.observe: bev needs a TopDownRenderer")
            view = View(self.bev_size, self.bev_size, self.bev_m_per_px, tuple(world.ego.xy))
            out["bev"] = bev_renderer.render_world(world, view)
        return out


__all__ = ["KEYS", "SensorSuite"]
