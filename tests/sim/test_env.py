"""Tests for sim.env: the gymnasium env drivecot/Town-v0 (spaces, checker, seeding, rendering,
config validation, reward and episode ends)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim
from sim.follower import RouteFollower
from sim.topdown import BGR

SMALL = {"map": "urban", "vehicles_count": 6, "pedestrians_count": 4}


def _make(config: dict | None = None, **kw) -> gym.Env:
    return gym.make(sim.ENV_ID, config={**SMALL, **(config or {})}, **kw)


def test_make_and_spaces() -> None:
    """`import sim` registers the env; Box(3) actions [0,-1,0]..[1,1,1], 14 observations."""
    env = _make()
    assert sim.ENV_ID == "drivecot/Town-v0"
    space = env.action_space
    assert isinstance(space, gym.spaces.Box) and space.shape == (3,)
    np.testing.assert_array_equal(space.low, [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(space.high, [1.0, 1.0, 1.0])
    assert env.observation_space.shape == (14,)
    env.close()


def test_check_env() -> None:
    """gymnasium's checker passes (its warnings about infinite bounds are fine)."""
    env = _make(render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_reset_seed_reproducible_and_steps_finite() -> None:
    """reset(seed=s) twice gives the same observation; steps give finite, in-space obs."""
    env = _make()
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    o3, _ = env.reset(seed=6)
    assert not np.array_equal(o1, o3)
    env.reset(seed=5)
    env.action_space.seed(0)
    for k in range(40):
        action = env.action_space.sample() if k % 2 else np.array([0.6, 0.0, 0.0], np.float32)
        obs, reward, terminated, _, _ = env.step(action)
        assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
        assert np.isfinite(obs).all() and np.isfinite(reward)
        assert env.observation_space.contains(obs)
        assert not terminated
    env.close()


def _same_episode(seed: int, steps: int) -> np.ndarray:
    """Observations (steps, 14) of a fresh env driven with constant actions."""
    env = _make()
    env.reset(seed=seed)
    obs = [env.step(np.array([0.7, 0.05, 0.0], np.float32))[0] for _ in range(steps)]
    env.close()
    return np.array(obs)


def test_episode_replays_across_env_instances() -> None:
    """Two env instances, same seed and actions: the same observations bit for bit."""
    np.testing.assert_array_equal(_same_episode(2, 60), _same_episode(2, 60))


def test_render_rgb_array_shows_route_and_ego() -> None:
    """render() is (H, W, 3) uint8 of the screen size, with route and ego colours present."""
    env = _make({"screen_width": 320, "screen_height": 240, "m_per_px": 0.25},
                render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert isinstance(img, np.ndarray)
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    for name in ("route", "ego"):
        rgb = np.array(BGR[name][::-1], np.uint8)
        count = int(np.all(img == rgb, axis=-1).sum())
        assert count > 20, (name, count)
    # the ego is drawn at the image centre
    ego_rgb = np.array(BGR["ego"][::-1], np.uint8)
    ys, xs = np.nonzero(np.all(img == ego_rgb, axis=-1))
    assert abs(xs.mean() - 160) < 10 and abs(ys.mean() - 120) < 10
    env.close()


@pytest.mark.parametrize("config, words", [
    ({"no_such_key": 3}, ["'no_such_key'", "value 3"]),
    ({"vehicles_count": -2}, ["'vehicles_count' = -2"]),
    ({"map_params": {"blocks_x": 1}}, ["'blocks_x' = 1", "range"]),
    ({"map": "atlantis"}, ["map", "'atlantis'"]),
    ({"duration_s": -1.0}, ["'duration_s' = -1.0"]),
    ({"screen_width": 4}, ["'screen_width' = 4"]),
    ({"ego": {"foo": 1}}, ["foo", "value 1"]),
])
def test_bad_config_raises_value_error_naming_it(config: dict, words: list[str]) -> None:
    """Bad configs fail loudly, the message naming the key and the value."""
    with pytest.raises(ValueError) as err:
        env = _make(config)
        env.reset(seed=0)
    msg = str(err.value)
    for w in words:
        assert w in msg, msg


def test_follower_earns_reward_and_progress() -> None:
    """RouteFollower on the env's route for 200 steps: positive reward, route progress."""
    env = _make({"vehicles_count": 0, "pedestrians_count": 0, "route_length_m": 300.0})
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    driver = RouteFollower(u.route)
    total, progress0 = 0.0, float(obs[9])
    for _ in range(200):
        w = u.world
        action = driver.control(w.ego.xy, w.ego.heading, w.ego.speed, float(obs[8]) or 8.0,
                                np.zeros((0, 2)))
        obs, reward, terminated, truncated, info = env.step(np.array(action, np.float32))
        total += reward
        if terminated or truncated:
            break
    assert total > 20.0, total
    assert obs[9] > progress0 + 0.05
    assert info["route_index"] > 20 and not info["crashed"]
    assert u.collisions == []
    env.close()


def test_truncates_at_duration() -> None:
    """duration_s = 1 s: truncated exactly at the 20th step."""
    env = _make({"duration_s": 1.0})
    env.reset(seed=0)
    flags = [env.step(np.zeros(3, np.float32))[3] for _ in range(20)]
    assert flags == [False] * 19 + [True]
    env.close()


@pytest.mark.parametrize("terminate", [False, True])
def test_collision_penalised(terminate: bool) -> None:
    """A pedestrian stepping onto the ego: reward -10 (plus progress), crashed, and terminated
    only with terminate_on_collision."""
    env = _make({"vehicles_count": 0, "pedestrians_count": 0,
                 "terminate_on_collision": terminate})
    env.reset(seed=0)
    u = env.unwrapped
    xy = u.world.ego.xy
    pid = u.world.walkers.script_crossing(xy + np.array([1.5, 1.5]), xy, 1.0)
    hits = []
    for _ in range(20):
        _, reward, terminated, _, info = env.step(np.zeros(3, np.float32))
        if info["crashed"]:
            hits.append((reward, terminated, info))
    assert len(hits) == 1
    reward, terminated, info = hits[0]
    assert reward == pytest.approx(-10.0)
    assert terminated is terminate
    assert pid in {info["collisions"][0].id_a, info["collisions"][0].id_b}
    assert len(u.collisions) == 1
    env.close()


SENSORS = {"cameras": [{"id": "CAM_FRONT", "x": 0.8, "y": 0.0, "z": 1.6}],
           "camera_size": [128, 64], "lidar": {"channels": 4, "horizontal_resolution_deg": 4.0},
           "depth": True, "semantic": True, "bev": True, "bev_size": 64}


def test_sensors_dict_observation_and_check_env() -> None:
    """A small sensor config: a Dict observation (ego state, camera RGB / depth / semantic,
    zero-padded LiDAR with its count, BEV) that gymnasium's checker accepts."""
    env = _make({"sensors": SENSORS, "weather": "HardRainNoon"}, render_mode="rgb_array")
    space = env.observation_space
    assert isinstance(space, gym.spaces.Dict)
    assert set(space) == {"ego", "CAM_FRONT", "CAM_FRONT_depth", "CAM_FRONT_semantic",
                          "LIDAR_TOP", "LIDAR_TOP_count", "bev"}
    assert space["CAM_FRONT"].shape == (64, 128, 3) and space["LIDAR_TOP"].shape == (360, 4)
    obs, _ = env.reset(seed=0)
    assert space.contains(obs)
    n = int(obs["LIDAR_TOP_count"])
    assert 0 < n <= 360 and not obs["LIDAR_TOP"][n:].any()
    assert obs["CAM_FRONT"].std() > 5 and obs["bev"].shape == (64, 64, 3)
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("sensors, words", [
    ({"cameras": [{"id": "C", "x": 0, "y": 0, "z": 1.5, "fov": 0.0}]}, ["fov", "0.0"]),
    ({"cameras": [{"id": "C", "x": 0, "y": 0, "z": 1.5, "zoom": 2}]}, ["'zoom'", "value 2"]),
    ({"lidar": {"channels": 0}}, ["channels=0"]),
    ({"radar": True}, ["'radar'"]),
    ({"camera_size": [0, 10]}, ["camera_size"]),
])
def test_bad_sensor_config_raises(sensors: dict, words: list[str]) -> None:
    """Bad sensor configs fail when the env is made, naming the key and value."""
    with pytest.raises(ValueError) as err:
        _make({"sensors": sensors})
    for w in words:
        assert w in str(err.value), str(err.value)


def test_bad_weather_lists_presets() -> None:
    with pytest.raises(ValueError, match="ClearNoon") as err:
        _make({"weather": "Sunny"})
    assert "'Sunny'" in str(err.value) and "HardRainNight" in str(err.value)


@pytest.mark.parametrize("bad", [[np.nan, 0.0, 0.0], [0.5, 0.0, np.nan]])
def test_a_non_finite_action_raises_and_leaves_the_env_usable(bad) -> None:
    env = _make()
    obs, _ = env.reset(seed=3)
    env.step([0.5, 0.0, 0.0])
    t, before = env.unwrapped.world.t, env.unwrapped.world.ego
    with pytest.raises(ValueError, match="must be finite"):
        env.step(bad)
    assert env.unwrapped.world.t == t and env.unwrapped.world.ego == before
    obs, *_ = env.step([0.5, 0.0, 0.0])
    assert np.all(np.isfinite(obs))
    env.close()
