"""LiDAR: ranges against boxes and the ground, culling, the ego excluded, spec validation."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sim.actors import ActorTable
from sim.map import PropKind, Props
from sim.sensors.lidar import (
    Boxes,
    LidarSpec,
    SensorPose,
    lidar_scan,
    lidar_topdown_png,
    scan_world,
    sensor_pose,
)
from sim.types import ActorKind, Controller

SPEC = LidarSpec()
POSE = SensorPose(0.0, 0.0, SPEC.z, 0.0)


def one_box(x: float, y: float, half_l: float = 2.0, half_w: float = 1.0, h: float = 3.0,
            yaw: float = 0.0) -> Boxes:
    return Boxes(np.array([[x, y]]), np.array([yaw]), np.array([half_l]), np.array([half_w]),
                 np.array([h]))


def obstacle_points(pts: np.ndarray, z0: float) -> np.ndarray:
    """Points clearly above the ground (sensor frame)."""
    return pts[pts[:, 2] > -z0 + 0.05]


def test_box_ahead_at_right_range() -> None:
    pts = lidar_scan(POSE, one_box(10.0, 0.0), SPEC)
    ahead = obstacle_points(pts, SPEC.z)
    ahead = ahead[np.abs(ahead[:, 1]) < 0.3]
    assert len(ahead) > 5
    np.testing.assert_allclose(ahead[:, 0], 10.0 - 2.0, atol=1e-4)  # the rear face at x = 8 m


def test_box_to_the_right_is_at_positive_y() -> None:
    # World heading pi/2 faces +y; a box at world (-6, 0) then lies to the sensor's right...
    # (right of travel is (-sin h, cos h) = (-1, 0)).
    pose = SensorPose(0.0, 0.0, SPEC.z, math.pi / 2)
    pts = obstacle_points(lidar_scan(pose, one_box(-6.0, 0.0, 1.0, 1.0), SPEC), SPEC.z)
    assert len(pts) > 0
    assert np.all(pts[:, 1] > 4.9) and np.all(np.abs(pts[:, 0]) < 1.5)
    np.testing.assert_allclose(pts[:, 1].min(), 5.0, atol=1e-3)


def test_rotated_box_face() -> None:
    pts = lidar_scan(POSE, one_box(10.0, 0.0, 2.0, 1.0, yaw=math.pi / 2), SPEC)
    ahead = obstacle_points(pts, SPEC.z)
    ahead = ahead[np.abs(ahead[:, 1]) < 0.3]
    np.testing.assert_allclose(ahead[:, 0], 9.0, atol=1e-4)  # the long side faces us


def test_ground_points_at_minus_mount_height() -> None:
    pts = lidar_scan(POSE, Boxes.empty(), SPEC)
    assert len(pts) > 0
    np.testing.assert_allclose(pts[:, 2], -SPEC.z, atol=1e-4)
    # Every channel aiming below the horizon and reaching the ground within range gives a full
    # ring; the rest miss.
    el = SPEC.elevations_rad
    reach = (el < 0) & (SPEC.z / np.sin(-np.minimum(el, -1e-9)) <= SPEC.range_m)
    assert len(pts) == int(reach.sum()) * SPEC.columns
    assert pts.dtype == np.float32 and pts.shape[1] == 4


def test_nothing_beyond_range() -> None:
    spec = LidarSpec(range_m=20.0)
    far = one_box(40.0, 0.0, 2.0, 2.0, 10.0)
    pts = lidar_scan(POSE, far, spec)
    assert np.linalg.norm(pts[:, :3], axis=1).max() <= 20.0 + 1e-4
    assert len(obstacle_points(pts, spec.z)) == 0
    near = lidar_scan(POSE, one_box(15.0, 0.0, 2.0, 2.0, 10.0), spec)
    assert len(obstacle_points(near, spec.z)) > 0


def test_point_count_channels_times_columns_minus_misses() -> None:
    spec = LidarSpec(channels=16, points_per_channel=360)
    # A ring of tall walls around the sensor: every ray hits something.
    walls = Boxes(np.array([[30.0, 0.0], [-30.0, 0.0], [0.0, 30.0], [0.0, -30.0]]),
                  np.zeros(4), np.array([1.0, 1.0, 40.0, 40.0]), np.array([40.0, 40.0, 1.0, 1.0]),
                  np.full(4, 200.0))
    pts = lidar_scan(POSE, walls, spec)
    assert len(pts) == 16 * 360
    assert spec.columns == 360


def test_intensity_range_and_incidence() -> None:
    pts = lidar_scan(POSE, one_box(10.0, 0.0), SPEC)
    assert np.all((pts[:, 3] > 0) & (pts[:, 3] <= 1))
    wall = obstacle_points(pts, SPEC.z)
    head_on = wall[np.abs(wall[:, 1]) < 0.1, 3].max()
    ground_far = pts[(pts[:, 2] < -SPEC.z + 0.01) & (np.linalg.norm(pts[:, :2], axis=1) > 30)]
    assert head_on > ground_far[:, 3].max()  # grazing ground returns are weaker


def test_tilted_mount_matches_level_for_tiny_pitch() -> None:
    b = Boxes.concat([one_box(10.0, 3.0), one_box(-7.0, -4.0, 1.0, 0.5, 1.5, 0.7)])
    a = lidar_scan(POSE, b, SPEC)
    t = lidar_scan(POSE, b, LidarSpec(pitch=1e-6))
    assert len(a) == len(t)
    np.testing.assert_allclose(np.sort(np.linalg.norm(a[:, :3], axis=1)),
                               np.sort(np.linalg.norm(t[:, :3], axis=1)), atol=1e-3)


def test_yawed_mount_turns_the_points() -> None:
    spec = LidarSpec(yaw=90.0)  # sensor x looks along the ego's right
    pose = sensor_pose(np.zeros(2), 0.0, spec)
    pts = obstacle_points(lidar_scan(pose, one_box(10.0, 0.0), spec), spec.z)
    # The box is ahead of the ego = to the sensor's left (negative y).
    assert np.all(pts[:, 1] < -7.9)


def _table(xy: np.ndarray, heading: np.ndarray, length: float = 4.6, width: float = 1.9,
           height: float = 1.5) -> ActorTable:
    n = len(xy)
    return ActorTable(
        id=np.arange(n, dtype=np.int64), kind=np.full(n, int(ActorKind.VEHICLE)),
        controller=np.full(n, int(Controller.TRAFFIC)), xy=xy, heading=heading,
        speed=np.zeros(n), length=np.full(n, length), width=np.full(n, width),
        height=np.full(n, height), lane=-np.ones(n, np.int64), s=np.zeros(n),
        role=np.zeros(n, np.int64))


def test_scan_world_skips_the_ego_and_sees_props() -> None:
    table = _table(np.array([[0.0, 0.0], [12.0, 0.0]]), np.zeros(2))
    props = Props(kind=np.array([PropKind.BUILDING]), center=np.array([[0.0, -20.0]]),
                  size=np.array([[10.0, 4.0, 12.0]]), yaw=np.zeros(1))
    world = SimpleNamespace(actors=lambda: table, map=SimpleNamespace(props=props))
    pts = scan_world(world, SPEC)
    obst = obstacle_points(pts, SPEC.z)
    # Nothing within the ego's own box (the mount sits inside it).
    assert np.all(np.linalg.norm(obst[:, :2], axis=1) > 2.5)
    ahead = obst[np.abs(obst[:, 1]) < 0.3]
    ahead = ahead[ahead[:, 0] > 0]
    np.testing.assert_allclose(ahead[:, 0].min(), 12.0 - 2.3 - SPEC.x, atol=1e-3)
    left = obst[obst[:, 1] < -15]  # world -y is the ego's left
    np.testing.assert_allclose(-left[:, 1].max(), 18.0, atol=1e-3)


@pytest.mark.parametrize(("changes", "field"), [
    ({"channels": 0}, "channels"),
    ({"range_m": 0.0}, "range_m"),
    ({"range_m": -5.0}, "range_m"),
    ({"upper_fov_deg": -40.0}, "upper_fov_deg"),
    ({"horizontal_resolution_deg": 0.0}, "horizontal_resolution_deg"),
    ({"points_per_channel": 0}, "points_per_channel"),
    ({"lower_fov_deg": -100.0}, "lower_fov_deg"),
])
def test_bad_specs_rejected(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        LidarSpec(**changes)


def test_topdown_png() -> None:
    pts = lidar_scan(POSE, one_box(10.0, 0.0), SPEC)
    img = lidar_topdown_png(pts, 256, 30.0)
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    # The box ahead shows up above the centre.
    assert img[:120, 118:138].sum() > 0
