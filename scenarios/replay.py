"""Replay a run log (scenarios.runner) deterministically and render it to a video.

`replay(log)` re-simulates the run from the log's world config, seed and per-tick controls
(the world is deterministic given those) and yields the `ActorTable` of every snapshot (T + 1:
after the reset and after each step), checking each one's digest against the log; a mismatch
raises `ReplayMismatch` naming the tick. Scenarios of the registry are rebuilt from the log's
"scenario_specs" (others must be passed again as `scenarios=`); the ego starts where the run
started it (meta "start": a scenario may place it, ParkingExit does).
A log with route weather keyframes (meta "weathers", per-snapshot "route_pct") gets the same
`World.weather` at every snapshot as the run had.

    drivecot-replay LOG --out FILE.mp4 [--sensors front|none|rig|RIG.json] [--every N]
                    [--width 480 --height 256] [--bev-px 384]

writes an mp4 (cv2.VideoWriter, mp4v) of the top-down view (sim.topdown, 0.25 m/px around
the ego, the route drawn) beside the cameras of `--sensors`, re-rendered from the replayed
world under its weather: `front` (default) CAM_FRONT of sim.sensors.camera.rig at --width x
--height; `rig` the six cameras of that rig, tiled; `none` no camera; or a JSON file listing
camera dicts {"id", "x", "y", "z", "roll", "pitch", "yaw", "fov", "width", "height"} (a list,
or {"cameras": [...]}; roll / pitch / yaw / fov / width / height default as in CameraSpec),
each a `sim.sensors.camera.CameraSpec` (a bad one is an error naming the field). One camera
is scaled to the BEV's height; several are tiled in two rows. The time, speed and, when the
log has it, the CoT final decision are written on each frame.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scenarios.runner import Scenario
from sim.actors import ActorTable
from sim.config import WorldConfig
from sim.route import Route
from sim.sensors.camera import CameraSpec, rig
from sim.sensors.weather import Weather, weather_at
from sim.world import World

SENSOR_NAMES = ("front", "none", "rig")
CAMERA_KEYS = ("id", "x", "y", "z", "roll", "pitch", "yaw", "fov", "width", "height")


class ReplayMismatch(RuntimeError):
    """The replayed world differs from the logged one at some tick."""


@dataclass(frozen=True)
class RunLog:
    """A loaded run log: meta (dict, see scenarios.runner), the route, controls (T, 3),
    digests (T + 1,), decisions (T,), the compact actor arrays (name -> array) and route_pct
    (T + 1,) (None in logs written before it)."""

    meta: dict
    route: Route
    controls: np.ndarray
    digests: tuple[str, ...]
    decisions: tuple[str, ...]
    actors: dict
    route_pct: np.ndarray | None = None

    @property
    def ticks(self) -> int:
        return len(self.controls)

    @staticmethod
    def load(path: Path | str) -> RunLog:
        with np.load(Path(path), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            route = Route(z["route_points"], z["route_options"], z["route_lanes"], z["route_s"],
                          z["route_heading"])
            actors = {k: z[k] for k in z.files if k.startswith("actor_")}
            pct = z["route_pct"] if "route_pct" in z.files else None
            return RunLog(meta, route, z["controls"], tuple(str(d) for d in z["digests"]),
                          tuple(str(d) for d in z["decisions"]), actors, pct)

    def keyframes(self) -> list[tuple[float, Weather]]:
        """The run's weather keyframes ([] when it kept the config's weather)."""
        return [(float(p), Weather(**w)) for p, w in self.meta.get("weathers") or ()]


def replay_worlds(log: RunLog | Path | str, scenarios: Sequence[Scenario] = ()
                  ) -> Iterator[tuple[int, World]]:
    """(snapshot index, world) for every snapshot, digests verified. The same World object is
    yielded each time, stepped in between."""
    if not isinstance(log, RunLog):
        log = RunLog.load(log)
    world = World(WorldConfig.from_dict(log.meta["config"]))
    route = log.route
    start = log.meta.get("start") or [*route.points[0], route.heading[0]]
    world.reset(int(log.meta["seed"]), np.asarray(start[:2], float), float(start[2]),
                route=route)
    if not scenarios and log.meta.get("scenario_specs"):  # rebuilt from the log
        from scenarios.registry import make_scenario

        scenarios = [make_scenario(**s) for s in log.meta["scenario_specs"]]
    for sc in scenarios:
        sc.setup(world, route)
    keyframes = log.keyframes() if log.route_pct is not None else []
    for k in range(log.ticks + 1):
        if k > 0:
            for sc in scenarios:
                sc.tick(world)
            throttle, steer, brake = (float(v) for v in log.controls[k - 1])
            world.step(throttle, steer, brake)
        got = world.actors().digest()
        if got != log.digests[k]:
            raise ReplayMismatch(
                f"replay differs from the log at snapshot {k} (t = {world.t:.2f} s): digest "
                f"{got[:12]} != logged {log.digests[k][:12]}; the config, seed, scenarios or "
                "simulator code changed since the run")
        if keyframes:
            world.weather = weather_at(keyframes, float(log.route_pct[k]))
        yield k, world


def replay(log: RunLog | Path | str, scenarios: Sequence[Scenario] = ()
           ) -> Iterator[ActorTable]:
    """The actor table of every snapshot of the run (T + 1), re-simulated and verified."""
    for _, world in replay_worlds(log, scenarios):
        yield world.actors()


def _text(img: np.ndarray, lines: list[str]) -> None:
    for i, line in enumerate(lines):
        org = (8, 22 + 22 * i)
        cv2.putText(img, line, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, line, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1,
                    cv2.LINE_AA)


def load_rig(path: Path | str) -> tuple[CameraSpec, ...]:
    """Cameras from a JSON file: a list of camera dicts (or {"cameras": [...]}), each with the
    `CameraSpec` fields. ValueError naming the file, camera and field when one is bad."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"rig {path}: {e}") from None
    if isinstance(data, dict) and set(data) == {"cameras"}:
        data = data["cameras"]
    if not isinstance(data, list) or not data:
        raise ValueError(f"rig {path}: must be a non-empty list of camera objects "
                         f"(or {{\"cameras\": [...]}})")
    out: list[CameraSpec] = []
    for i, d in enumerate(data):
        if not isinstance(d, dict):
            raise ValueError(f"rig {path}: camera {i} must be an object, not {d!r}")
        unknown = sorted(set(d) - set(CAMERA_KEYS))
        if unknown:
            raise ValueError(f"rig {path}: camera {i}: unknown field {unknown[0]!r}; "
                             f"known: {', '.join(CAMERA_KEYS)}")
        missing = [k for k in ("id", "x", "y", "z") if k not in d]
        if missing:
            raise ValueError(f"rig {path}: camera {i}: missing field {missing[0]!r}")
        if not isinstance(d["id"], str) or not d["id"]:
            raise ValueError(f"rig {path}: camera {i}: id = {d['id']!r} must be a non-empty "
                             "string")
        try:
            out.append(CameraSpec(**d))
        except ValueError as e:
            raise ValueError(f"rig {path}: {e}") from None
    ids = [c.id for c in out]
    dup = next((c for c in ids if ids.count(c) > 1), None)
    if dup is not None:
        raise ValueError(f"rig {path}: camera id {dup!r} given twice")
    return tuple(out)


def sensor_rig(sensors: str | Path, width: int = 480, height: int = 256
               ) -> tuple[CameraSpec, ...]:
    """The cameras of a `--sensors` value: front, none, rig or a JSON rig file (module
    docstring)."""
    if str(sensors) == "none":
        return ()
    if str(sensors) in ("front", "rig"):
        cams = rig(width, height)
        return cams if str(sensors) == "rig" else tuple(c for c in cams if c.id == "CAM_FRONT")
    path = Path(sensors)
    if not path.is_file():
        raise ValueError(f"--sensors {str(sensors)!r}: one of {', '.join(SENSOR_NAMES)} or a "
                         "JSON rig file")
    return load_rig(path)


def _fit_height(img: np.ndarray, h: int) -> np.ndarray:
    return cv2.resize(img, (max(1, round(img.shape[1] * h / img.shape[0])), h))


def tile_cameras(images: Sequence[np.ndarray], height: int) -> np.ndarray | None:
    """One camera scaled to `height`; several in two rows of height // 2 (rows padded black
    to the widest, the whole padded to `height`). None for no camera."""
    if not images:
        return None
    if len(images) == 1:
        return _fit_height(images[0], height)
    cols = -(-len(images) // 2)
    row_h = height // 2
    rows = [np.concatenate([_fit_height(im, row_h) for im in images[i:i + cols]], axis=1)
            for i in range(0, len(images), cols)]
    w = max(r.shape[1] for r in rows)
    out = np.zeros((height, w, 3), np.uint8)
    for i, r in enumerate(rows):
        out[i * row_h:i * row_h + row_h, :r.shape[1]] = r
    return out


def render_video(log: RunLog | Path | str, out: Path | str,
                 sensors: str | Path | Sequence[CameraSpec] = "front", every: int = 1,
                 width: int = 480, height: int = 256, bev_px: int = 384) -> int:
    """Write the replay video; returns the number of frames written. `sensors`: a `--sensors`
    value (`sensor_rig`) or the camera specs themselves."""
    from sim.sensors import Scene, look, render_camera
    from sim.topdown import TopDownRenderer, View

    specs = (sensor_rig(sensors, width, height) if isinstance(sensors, str | Path)
             else tuple(sensors))
    if not isinstance(log, RunLog):
        log = RunLog.load(log)
    fps = 20.0 / max(every, 1)
    writer = None
    frames = 0
    renderer = None
    look_of = world_look = None
    route_xy = np.asarray(log.route.points, float)
    for k, world in replay_worlds(log):
        if k % max(every, 1):
            continue
        if renderer is None:
            renderer = TopDownRenderer(world.map)
        if world.weather is not look_of:
            look_of, world_look = world.weather, look(world.weather)
        bev = renderer.render_world(world, View(bev_px, bev_px, 0.25,
                                                (float(world.ego.x), float(world.ego.y))),
                                    route_xy)
        panels = [bev]
        if specs:
            scene = Scene.from_world(world)
            cams = tile_cameras([render_camera(scene, spec, world_look, depth=False,
                                               semantic=False).rgb for spec in specs], bev_px)
            panels.append(cams)
        frame = np.ascontiguousarray(np.concatenate(panels, axis=1)[:, :, ::-1])
        lines = [f"t {world.t:6.2f} s  v {world.ego.speed * 3.6:5.1f} km/h"]
        if 0 < k <= len(log.decisions) and log.decisions[k - 1]:
            lines.append(f"decision: {log.decisions[k - 1]}")
        _text(frame, lines)
        if writer is None:
            h, w = frame.shape[:2]
            writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
            if not writer.isOpened():
                raise RuntimeError(f"cannot open a video writer for {out}")
        writer.write(frame)
        frames += 1
    if writer is not None:
        writer.release()
    return frames


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="drivecot-replay", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="FILE.mp4")
    ap.add_argument("--sensors", default="front",
                    help="front (default), none, rig (the six default cameras) or a JSON rig "
                         "file of camera dicts")
    ap.add_argument("--every", type=int, default=1, help="write every N-th snapshot")
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=256)
    ap.add_argument("--bev-px", type=int, default=384)
    a = ap.parse_args(argv)
    try:
        specs = sensor_rig(a.sensors, a.width, a.height)
    except ValueError as e:
        print(f"drivecot-replay: {e}", file=sys.stderr)
        return 2
    a.out.parent.mkdir(parents=True, exist_ok=True)
    try:
        n = render_video(a.log, a.out, specs, a.every, a.width, a.height, a.bev_px)
    except ReplayMismatch as e:
        print(f"drivecot-replay: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"video": str(a.out), "frames": n}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
