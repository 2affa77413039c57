"""DriveCoT-Agent as a route-runner driver (scenarios.runner's Driver protocol), closed loop:
cameras -> model -> CoT -> `expert.cot.decide` -> target speed; predicted waypoints -> steering;
the expert's two PIDs (expert.forecast.pid_control) turn both into throttle / steer / brake.

What the agent sees: the six cameras of its training dataset (their calibration and size from
the run's `dataset.json`, written by drivecot-train), rendered from the world, passed through
JPEG at the dataset's quality (the lossy step the training images went through) and decoded
at the model's resolution; its own speed; the route (the navigation command of the next
junction, how far that junction is and whether the ego is inside one, and a target point 30 m
along it, as the expert's labels define them: expert.navigation); the speed
limit of its lane (from the map, as a driver reads signs); and, for its two safety layers
only (the creep net's box and the emergency brake, agent.emergency; the CoT never sees it),
the roof LiDAR. Nothing else of the world.

Every `every_ticks` ticks (default 5: 4 Hz) it renders and runs the model on the clip of the
current frame and the frames 10 and 20 ticks before (2 Hz, as trained; the earliest frames
repeat the first one); between inferences it keeps the last prediction, its waypoints moved
into the current ego frame. The direct-decision variant has no CoT: its decision maps to a
target speed by `direct_target_kmh`. `last_cot` holds the last predicted CoT (None for the direct
variant), which run logs and videos show.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from agent.calibration import load_thresholds
from agent.checkpoint import load_model, run_and_weights
from agent.corridor import on_path, path_arc
from agent.data import DATASET_INFO
from agent.decision import final_decisions, predicted_cots, prior_thresholds
from agent.emergency import (
    EmergencyConfig,
    GapTrack,
    Movers,
    blobs,
    crossing_gap,
    standing_cap_mps,
)
from agent.light import crop, load_light, with_light_view
from agent.model import MODEL_INPUTS
from dataset.reader import decode_jpeg, reduced_flag
from dataset.record import encode_jpeg
from dataset.schema import VIEWS
from expert.config import ExpertConfig
from expert.cot import CoT, FinalDecision, decide
from expert.forecast import pid_control
from expert.navigation import Navigation, navigation
from expert.pid import PID
from expert.route_view import RouteView, to_ego, to_world
from sim.fields import from_file
from sim.map import Map
from sim.route import Route
from sim.sensors.camera import CameraSpec, rig
from sim.sensors.lidar import LidarSpec, scan_world
from sim.sensors.suite import SensorSuite
from sim.types import LightState

FRAME_GAP_TICKS = 10  # 2 Hz frames at 20 Hz
STATS = ("ticks", "creep", "aeb_capped", "aeb_full_brake")  # CoTDriver.stats()'s keys


@dataclass(frozen=True)
class DriverConfig:
    """every_ticks: ticks between inferences (must divide FRAME_GAP_TICKS); threads: torch
    threads for inference; seed: the rain-streak stream of the rendered cameras.

    Thresholds of the binary heads: `calibration` applies the run's calibration.json (fitted
    on validation data; agent.calibration) where it has one; `prior_correction` instead undoes
    the focal alpha (agent.decision.prior_thresholds).

    Stop signs: once the ego has stood still (below `full_stop_mps`) while a stop-sign hazard
    is predicted, the sign counts as cleared, as the expert clears it, and stop-sign hazards
    are ignored for the next `stop_clear_m` of travel (a clip cannot show that it stopped).

    Hold: the target speed is the lowest of the inferences' targets over the last `hold_s`
    (the current one included), so a hazard or a brake the learned heads see in one frame
    and miss in the next still slows the car: frame-to-frame flicker between braking and the
    limit otherwise lets the PID creep into what it brakes for. 0 turns it off.

    The creep safety net (`creep`, as TransFuser++'s): after `creep_after_s` at rest with no
    hazard the driver trusts (a light hazard whose light its light-state head sees red or
    yellow; a stop sign not yet cleared), it drives
    at `creep_kmh` for `creep_s`, unless something is in the box ahead: its predicted ahead
    vehicle within `creep_clear_m`, or (`creep_lidar`) a LiDAR return (sim.sensors.lidar's
    default roof mount, scanned only while the net would creep) in the box that the creep
    sweeps: along the planned waypoints from the front bumper to `creep_clear_m` ahead of it
    (`on_path`), within `creep_box_margin_m` of the ego's width on each side and at least
    `creep_box_min_z_m` above the ground: parked cars, props and actors that are no "ahead
    vehicle" of the CoT, which the net would otherwise push into. A car that a pull-out
    steers past does not hold it.

    The emergency brake (`aeb`, as agent.emergency, its parameters `emergency`): the LiDAR's
    returns on the planned path and small movers heading into it cap the target speed at one
    from which the ego stops short of them; the CoT stays the model's.

    The light view (`light_net`): where the run has one (agent.light), the CoT's light state
    and light hazard are its predictions (from the front camera at the dataset's resolution),
    not the main network's.
    """

    every_ticks: int = 5
    threads: int = 1
    seed: int = 0
    calibration: bool = True
    prior_correction: bool = False
    full_stop_mps: float = 0.1
    stop_clear_m: float = 25.0
    hold_s: float = 0.5
    creep: bool = True
    creep_after_s: float = 15.0
    creep_s: float = 2.0
    creep_kmh: float = 6.0
    creep_clear_m: float = 5.0
    creep_lidar: bool = True
    creep_box_margin_m: float = 0.3
    creep_box_min_z_m: float = 0.3
    aeb: bool = True
    emergency: EmergencyConfig = field(default_factory=EmergencyConfig)
    light_net: bool = True

    def __post_init__(self) -> None:
        if self.every_ticks < 1 or FRAME_GAP_TICKS % self.every_ticks:
            raise ValueError(f"DriverConfig: every_ticks {self.every_ticks} must divide "
                             f"{FRAME_GAP_TICKS}")


def direct_target_kmh(decision: FinalDecision, speed_limit_kmh: float, ego_kmh: float,
                      cfg: ExpertConfig) -> float:
    """Target speed (km/h) of a direct-variant decision (it predicts no ahead speed): follow
    holds the current speed but at least the near-static approach speed (from rest, holding
    the current speed would never start), slow down takes a share of it, the rest as the
    expert."""
    return {FinalDecision.SPEED_LIMIT: speed_limit_kmh,
            FinalDecision.FOLLOW_AHEAD: min(max(ego_kmh, cfg.ahead.near_static_target_kmh),
                                            speed_limit_kmh),
            FinalDecision.SLOW_DOWN: cfg.ahead.slow_down_factor * ego_kmh,
            FinalDecision.SLOW_APPROACH: cfg.ahead.near_static_target_kmh,
            FinalDecision.CAUTIOUS_TURN: min(cfg.cautious_turn_kmh, speed_limit_kmh),
            FinalDecision.BRAKE: 0.0}[decision]


def dataset_cameras(run: Path) -> tuple[tuple[CameraSpec, ...], int]:
    """The training dataset's cameras (in VIEWS order) and JPEG quality, from the run's
    dataset.json; the default 704x384 rig at quality 90 when the run has none."""
    path = run / DATASET_INFO
    if not path.exists():
        return rig(), 90
    info = json.loads(path.read_text())
    cams = info["cameras"]
    specs = tuple(CameraSpec(cid, **{k: cams[cid][k] for k in (
        "x", "y", "z", "roll", "pitch", "yaw", "fov", "width", "height")})
        for cid in VIEWS if cid in cams)
    return specs, int(info["jpeg_quality"])


class CoTDriver:
    """The decision layer every CoT driver shares: a CoT (`_infer`, every `every_ticks`
    ticks) -> `expert.cot.decide`'s target speed, with the stop-sign cleared state and the
    creep safety net (DriverConfig); the planned waypoints -> steering; the expert's PIDs.
    A subclass's `_infer(world, kmh, nav)` (nav: expert.navigation's inputs, as the expert
    labels them) sets `last_cot` (None for a driver without one), `target_kmh` and
    `plan_world` (10, 2) world frame; it may call `_stop_sign_state`."""

    name = "cot"

    def __init__(self, config: DriverConfig | None = None):
        self.config = config or DriverConfig()
        self.expert_cfg = ExpertConfig()
        self.lidar = LidarSpec()
        self.last_cot: CoT | None = None

    def reset(self, world_map: Map, route: Route) -> None:
        self.map = world_map
        self.view = RouteView(route)
        self.in_junction = world_map.lanes.junction[route.lanes] >= 0
        self.lon, self.lat = PID(self.expert_cfg.lon), PID(self.expert_cfg.lat)
        self.tick = 0
        self.plan_world: np.ndarray | None = None  # planned waypoints (10, 2), world frame
        self.target_kmh = 0.0
        self.last_cot = None
        self.stop_cleared_at: np.ndarray | None = None  # ego xy where it stopped for a sign
        self.rest_ticks = 0  # consecutive ticks at rest
        self.recent: list[tuple[float, float]] = []  # (t s, target km/h) of recent inferences
        self.creep_ticks = 0  # ticks of creeping left
        self.gap_track = GapTrack()  # the nearest return on the path (agent.emergency)
        self.movers = Movers()
        self.cross_gap = math.inf  # m, where a mover's forecast meets the ego (inf: none)
        self.counts = dict.fromkeys(STATS, 0)  # ticks in which each safety layer acted

    def _infer(self, world, kmh: float, nav: Navigation) -> None:
        raise NotImplementedError

    def stats(self) -> dict[str, int]:
        """Ticks of this route so far, and those in which each safety layer acted (`STATS`):
        the creep net drove, the emergency brake lowered the target speed, it braked fully;
        results.json's driver_stats."""
        return dict(self.counts)

    def _plan(self, e, waypoints_ego: np.ndarray) -> None:
        """Keep waypoints (10, 2) of the ego frame now as the plan, in the world frame."""
        self.plan_world = to_world(np.asarray(waypoints_ego, np.float64), e.xy, e.heading)

    def _stop_sign_state(self, cot: CoT, e) -> CoT:
        """The CoT with the stop-sign hazard dropped while the sign counts as cleared
        (DriverConfig); re-decided when that changes it."""
        c = self.config
        if self.stop_cleared_at is not None and (
                np.hypot(*(e.xy - self.stop_cleared_at)) > c.stop_clear_m):
            self.stop_cleared_at = None
        if cot.stop_sign_hazard and self.stop_cleared_at is None and e.speed < c.full_stop_mps:
            self.stop_cleared_at = np.array(e.xy, np.float64)
        if cot.stop_sign_hazard and self.stop_cleared_at is not None:
            cot = replace(cot, stop_sign_hazard=False)
            final, target = decide(cot, self.expert_cfg)
            cot = replace(cot, final_decision=final, target_speed_kmh=target)
        return cot

    def _held_kmh(self, t: float) -> float:
        """The lowest target of the inferences of the last `hold_s` (DriverConfig), the one
        just made (at world time `t`) included."""
        self.recent = [(s, v) for s, v in self.recent if s > t - self.config.hold_s - 1e-9]
        self.recent.append((t, self.target_kmh))
        return min(v for _, v in self.recent)

    def _returns(self, world) -> np.ndarray:
        """A scan of the LiDAR (sim.sensors.lidar's default roof mount): its returns at least
        `creep_box_min_z_m` above the ground, in the ego frame (x forward, y right): (N, 2) m."""
        spec = self.lidar
        pts = scan_world(world, spec)  # sensor frame; the mount is level and faces forward
        high = pts[:, 2] + spec.z > self.config.creep_box_min_z_m
        return np.stack([pts[high, 0] + spec.x, pts[high, 1] + spec.y], axis=1).astype(
            np.float64)

    def _path_ego(self, e) -> np.ndarray:
        """The path ahead in the ego frame (K, 2) m: from its centre through the planned
        waypoints that still lie ahead of it (the plan is up to `every_ticks` old); straight
        ahead before the first plan or past its last waypoint."""
        ahead = np.zeros((0, 2)) if self.plan_world is None else \
            to_ego(self.plan_world, e.xy, e.heading)
        ahead = ahead[ahead[:, 0] > 0.0]
        return np.concatenate([np.zeros((1, 2)), ahead if len(ahead) else [[1.0, 0.0]]])

    def _box_occupied(self, world, returns: np.ndarray | None = None) -> bool:
        """Whether a LiDAR return (`returns`, as `_returns`; a new scan when None) lies in
        the creep box ahead of the ego (DriverConfig): the box swept along the planned
        waypoints (straight ahead before the first plan), which the creep drives, so a car that
        a pull-out steers past does not hold it."""
        c, ego = self.config, world.config.ego
        returns = self._returns(world) if returns is None else returns
        inside = on_path(returns, self._path_ego(world.ego), ego.length_m / 2,
                         c.creep_clear_m, ego.width_m / 2 + c.creep_box_margin_m)
        return bool(inside.any())

    def _scan(self, world, returns: np.ndarray) -> None:
        """The emergency brake's scan of `returns` (as `_returns`; agent.emergency): the
        nearest return on the path, tracked, and the movers' forecast."""
        c, e, ego = self.config.emergency, world.ego, world.config.ego
        half_len, path = ego.length_m / 2, self._path_ego(e)
        margin = min(c.margin_m, c.margin_s * e.speed)
        arc = path_arc(returns, path, ego.width_m / 2 + margin, half_len + c.range_m)
        arc = arc[arc >= half_len] - half_len
        gap = float(arc.min()) if len(arc) else math.inf
        self.gap_track = self.gap_track.update(gap, e.speed, world.t)
        if c.movers:
            found = blobs(returns, c.range_m, c.mover_max_m)  # ego frame -> world:
            cs, sn = math.cos(e.heading), math.sin(e.heading)
            xy = e.xy + found[:, :1] * [cs, sn] + found[:, 1:] * [-sn, cs]
            self.movers = self.movers.update(xy, world.t)
            self.cross_gap = crossing_gap(self.movers, e.xy, e.heading, e.speed, path, half_len,
                                          ego.width_m / 2 + c.margin_m, c)

    def _aeb_kmh(self, world, target_kmh: float, returns: Callable[[], np.ndarray]
                 ) -> tuple[float, bool]:
        """(the target speed capped by the emergency brake (agent.emergency), whether it
        brakes fully); `returns()` the LiDAR scan of this tick (asked every
        `emergency.every_ticks` ticks)."""
        c, e = self.config.emergency, world.ego
        if self.tick % c.every_ticks == 0:
            self._scan(world, returns())
        cap, full = self.gap_track.cap_mps(e.speed, world.t, c)
        if math.isfinite(self.cross_gap):
            cross = standing_cap_mps(self.cross_gap - e.speed * (world.t - self.gap_track.t_s), c)
            cap, full = min(cap, cross), full or e.speed > cross
        self.counts["aeb_capped"] += 3.6 * cap < target_kmh
        self.counts["aeb_full_brake"] += full
        return min(target_kmh, 3.6 * cap), full

    def _creep_kmh(self, target_kmh: float, speed_mps: float,
                   box_occupied: Callable[[], bool]) -> float:
        """The target speed with the creep safety net applied (DriverConfig);
        `box_occupied()` says whether the LiDAR sees something in its box (asked only while
        the net would creep)."""
        c, cot = self.config, self.last_cot
        if not c.creep or cot is None:
            return target_kmh
        self.rest_ticks = self.rest_ticks + 1 if speed_mps < c.full_stop_mps else 0
        red = cot.light_state in (LightState.RED, LightState.YELLOW)  # both light heads agree
        trusted = (cot.light_hazard and red) or cot.stop_sign_hazard
        blocked = cot.ahead_exists and cot.ahead_distance_m < c.creep_clear_m
        due = self.rest_ticks * self.dt >= c.creep_after_s
        if (due or self.creep_ticks > 0) and not (trusted or blocked) and c.creep_lidar:
            blocked = box_occupied()
        if trusted or blocked:
            self.creep_ticks = 0
        elif due:
            self.creep_ticks = round(c.creep_s / self.dt)
        if self.creep_ticks > 0 and target_kmh < c.creep_kmh:
            self.creep_ticks -= 1
            self.counts["creep"] += 1
            return c.creep_kmh
        return target_kmh

    def step(self, world) -> tuple[float, float, float]:
        e = world.ego
        self.dt = world.dt
        self.counts["ticks"] += 1
        self.view.update(e.xy)
        kmh = e.speed * 3.6
        if self.tick % self.config.every_ticks == 0 or self.plan_world is None:
            self._infer(world, kmh, navigation(world, self.view, self.in_junction,
                                               self.expert_cfg, world.config.ego.length_m / 2))
            self.held_kmh = self._held_kmh(world.t)
        ahead = to_ego(self.plan_world, e.xy, e.heading)
        k = int(np.argmax(ahead[:, 0] > 1.0)) if np.any(ahead[:, 0] > 1.0) else len(ahead) - 1
        wx, wy = ahead[k]
        steer_scale = self.expert_cfg.carla_max_steer_rad / world.config.ego.max_steer_rad
        returns = functools.cache(lambda: self._returns(world))  # one scan a tick at most
        target = self._creep_kmh(self.held_kmh, e.speed,
                                 lambda: self._box_occupied(world, returns()))
        full = False
        if self.config.aeb:
            target, full = self._aeb_kmh(world, target, returns)
        self.tick += 1
        throttle, steer, brake = pid_control(self.lon, self.lat, target, kmh,
                                             math.atan2(wy, wx), steer_scale)
        return (0.0, steer, 1.0) if full else (throttle, steer, brake)


class CheckpointDriver(CoTDriver):
    """The agent of the run folder `run` (agent.checkpoint) as a driver (module docstring)."""

    name = "agent"

    def __init__(self, run: str | Path, config: DriverConfig | None = None):
        super().__init__(config)
        self.run, weights = run_and_weights(run)  # RUN/best.pt loads best.pt, RUN model.pt
        self.model = load_model(weights).eval()
        self.mcfg = self.model.cfg
        cams, self.quality = dataset_cameras(self.run)
        if self.mcfg.views:
            by_id = {c.id: c for c in cams}
            cams = tuple(by_id[v] for v in self.mcfg.views)
        if len(cams) != self.mcfg.n_views:
            raise ValueError(f"{self.run}: the model takes {self.mcfg.n_views} views, the "
                             f"dataset has {len(cams)} cameras")
        self.suite = SensorSuite(cams)
        h, w = self.mcfg.image_hw
        self.size = (w, h)
        self.flag = reduced_flag((cams[0].width, cams[0].height), self.size)
        self.thresholds = (prior_thresholds(self.mcfg.focal_alpha) if self.config.prior_correction
                           else load_thresholds(self.run) if self.config.calibration else None)
        self.frozen = hasattr(self.model.backbone, "frame_features")
        self.light = load_light(self.run) if self.config.light_net else None
        if self.light is not None and self.light[0].cfg.view not in {c.id for c in cams}:
            raise ValueError(f"{self.run}: the light view's camera {self.light[0].cfg.view} "
                             f"is none of the model's views {[c.id for c in cams]}")
        torch.set_num_threads(self.config.threads)

    @classmethod
    def from_config_file(cls, run: str | Path, config_file: str = "") -> CheckpointDriver:
        """The driver of `run` with DriverConfig fields from a JSON file (drivecot-eval's
        --agent-config); defaults when `config_file` is empty. Unknown fields and bad values
        raise naming the file (sim.fields.from_file)."""
        return cls(run, from_file(DriverConfig, config_file) if config_file else None)

    def reset(self, world_map: Map, route: Route) -> None:
        super().reset(world_map, route)
        self.rng = np.random.default_rng(self.config.seed)
        self.frames: dict[int, torch.Tensor] = {}  # tick -> (V, 3, H, W) uint8 or features

    def _observe(self, world) -> tuple[np.ndarray, np.ndarray | None]:
        """(the views (V, 3, H, W) uint8 at the model's resolution, the light view's crop
        (3, h, W) at the dataset's resolution or None without a light view)."""
        obs = self.suite.observe(world, self.rng)
        h, w = self.mcfg.image_hw
        out = np.empty((len(self.suite.cameras), 3, h, w), np.uint8)
        light = None
        for v, cam in enumerate(self.suite.cameras):
            jpeg = encode_jpeg(obs[cam.id], self.quality)
            decode_jpeg(jpeg, self.flag, self.size, out[v])
            if self.light is not None and cam.id == self.light[0].cfg.view:
                light = np.ascontiguousarray(crop(decode_jpeg(jpeg), self.light[0].cfg))
        return out, light

    def _infer(self, world, kmh: float, nav: Navigation) -> None:
        e, limit_kmh = world.ego, nav.speed_limit_kmh
        views, light = self._observe(world)
        frame = torch.from_numpy(views)
        with torch.inference_mode():  # a frozen trunk runs once per frame, not per clip
            self.frames[self.tick] = self.model.frame_features(frame) if self.frozen else frame
        first = min(self.frames)
        ticks = [max(self.tick - k * FRAME_GAP_TICKS, first)
                 for k in range(self.mcfg.n_frames - 1, -1, -1)]
        self.frames = {t: f for t, f in self.frames.items()
                       if t > self.tick - (self.mcfg.n_frames - 1) * FRAME_GAP_TICKS - 1}
        clip = torch.stack([self.frames[t] for t in ticks], dim=1)  # (V, T, 3, H, W) or feats
        inputs = {"ego_speed_kmh": torch.tensor([kmh], dtype=torch.float32),
                  "command": torch.tensor([int(nav.command)]),
                  "target_point": torch.tensor(nav.target_point[None], dtype=torch.float32),
                  "near_point": torch.tensor(nav.near_point[None], dtype=torch.float32),
                  "speed_limit_kmh": torch.tensor([limit_kmh], dtype=torch.float32),
                  "junction": torch.tensor([int(nav.junction)]),
                  "junction_distance_m": torch.tensor([nav.junction_distance_m],
                                                      dtype=torch.float32)}
        with torch.inference_mode():
            out = self.model(clip[None], *(inputs[k] for k in MODEL_INPUTS[1:]))
        if self.mcfg.direct_decision:
            final, _ = final_decisions(out, inputs)
            self.target_kmh = direct_target_kmh(FinalDecision(int(final[0])), limit_kmh, kmh,
                                                self.expert_cfg)
        else:
            thresholds = self.thresholds
            if light is not None:
                net, threshold = self.light
                with torch.inference_mode():
                    logits = net(torch.from_numpy(light)[None])
                out, thresholds = with_light_view(out, thresholds, logits, threshold)
            cot = self._stop_sign_state(predicted_cots(out, inputs, thresholds)[0], e)
            self.last_cot = cot
            self.target_kmh = cot.target_speed_kmh
        self._plan(e, out["waypoints"][0].double().numpy())


__all__ = ["CheckpointDriver", "CoTDriver", "DriverConfig", "dataset_cameras",
           "direct_target_kmh"]
