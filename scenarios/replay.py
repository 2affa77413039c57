"""Replay a run log (scenarios.runner) deterministically and render it to a video.

`replay(log)` re-simulates the run from the log's world config, seed and per-tick controls
(the world is deterministic given those) and yields the `ActorTable` of every snapshot (T + 1:
after the reset and after each step), checking each one's digest against the log; a mismatch
raises `ReplayMismatch` naming the tick. Runs with scenarios replay only when the same scenario
objects are passed again (`scenarios=`), since the log keeps their effects only as digests.

    drivecot-replay LOG --out FILE.mp4 [--sensors front|none] [--every N]
                    [--width 480 --height 256] [--bev-px 384]

writes an mp4 (cv2.VideoWriter, mp4v) of the top-down view (sim.topdown, 0.25 m/px around
the ego, the route drawn) beside the front camera (CAM_FRONT of sim.sensors.camera.rig at
--width x --height, re-rendered from the replayed world; `--sensors none` leaves it out), with
the time, speed and, when the log has it, the CoT final decision written on each frame.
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

from scenarios.runner import Scenario, config_from_dict
from sim.actors import ActorTable
from sim.route import Route
from sim.world import World


class ReplayMismatch(RuntimeError):
    """The replayed world differs from the logged one at some tick."""


@dataclass(frozen=True)
class RunLog:
    """A loaded run log: meta (dict, see scenarios.runner), the route, controls (T, 3),
    digests (T + 1,), decisions (T,) and the compact actor arrays (name -> array)."""

    meta: dict
    route: Route
    controls: np.ndarray
    digests: tuple[str, ...]
    decisions: tuple[str, ...]
    actors: dict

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
            return RunLog(meta, route, z["controls"], tuple(str(d) for d in z["digests"]),
                          tuple(str(d) for d in z["decisions"]), actors)


def replay_worlds(log: RunLog | Path | str, scenarios: Sequence[Scenario] = ()
                  ) -> Iterator[tuple[int, World]]:
    """(snapshot index, world) for every snapshot, digests verified. The same World object is
    yielded each time, stepped in between."""
    if not isinstance(log, RunLog):
        log = RunLog.load(log)
    world = World(config_from_dict(log.meta["config"]))
    route = log.route
    world.reset(int(log.meta["seed"]), np.asarray(route.points[0], float),
                float(route.heading[0]))
    for sc in scenarios:
        sc.setup(world, route)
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


def render_video(log: RunLog | Path | str, out: Path | str, sensors: str = "front",
                 every: int = 1, width: int = 480, height: int = 256, bev_px: int = 384) -> int:
    """Write the replay video; returns the number of frames written."""
    from sim.sensors import Scene, look, render_camera, rig
    from sim.topdown import TopDownRenderer, View

    if not isinstance(log, RunLog):
        log = RunLog.load(log)
    if sensors not in ("front", "none"):
        raise ValueError(f"--sensors {sensors!r}: one of front, none")
    spec = next(s for s in rig(width, height) if s.id == "CAM_FRONT")
    fps = 20.0 / max(every, 1)
    writer = None
    frames = 0
    renderer = None
    route_xy = np.asarray(log.route.points, float)
    for k, world in replay_worlds(log):
        if k % max(every, 1):
            continue
        if renderer is None:
            renderer = TopDownRenderer(world.map)
            world_look = look(world.weather)
        bev = renderer.render_world(world, View(bev_px, bev_px, 0.25,
                                                (float(world.ego.x), float(world.ego.y))),
                                    route_xy)
        panels = [bev]
        if sensors == "front":
            cam = render_camera(Scene.from_world(world), spec, world_look, depth=False,
                                semantic=False).rgb
            scale = bev_px / cam.shape[0]
            panels.append(cv2.resize(cam, (round(cam.shape[1] * scale), bev_px)))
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
    ap.add_argument("--sensors", default="front", choices=("front", "none"))
    ap.add_argument("--every", type=int, default=1, help="write every N-th snapshot")
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=256)
    ap.add_argument("--bev-px", type=int, default=384)
    a = ap.parse_args(argv)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    try:
        n = render_video(a.log, a.out, a.sensors, a.every, a.width, a.height, a.bev_px)
    except ReplayMismatch as e:
        print(f"drivecot-replay: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"video": str(a.out), "frames": n}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
