"""A tiny real generation set-up shared by the generator and reader tests: the first route of
the built-in train set written as a route file, and a config small enough that three scenarios
generate in a few seconds (two 64x32 cameras, LiDAR on, a 20 m lead-in, 2 s windows)."""

from __future__ import annotations

import io
from pathlib import Path

from dataset.config import GenerateConfig
from dataset.generate import generate
from scenarios.route_file import read_routes, write_routes
from scenarios.route_sets import builtin_routes

TINY = GenerateConfig(resolution=(64, 32), cameras=("CAM_FRONT", "CAM_BACK"), lidar=True,
                      vehicles=6, pedestrians=4, lead_m=20.0, record_s=2.0,
                      trigger_timeout_s=20.0, shard_mb=0.05)
LIMIT = 3


def write_route_file(path: Path) -> Path:
    write_routes(path, builtin_routes("train")[:1])
    return path


def tiny_dataset(out: Path, routes_xml: Path, cfg: GenerateConfig = TINY) -> dict:
    """Generate the tiny dataset in this process; returns the summary."""
    return generate(read_routes(routes_xml), routes_xml.stem, out, cfg, workers=1,
                    limit=LIMIT, stream=io.StringIO())
