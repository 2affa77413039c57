"""The emergency brake's pieces (agent.emergency): the stopping speed, the gap track and its
cap, the mover blobs, their tracking and the crossing forecast."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.emergency import (
    EmergencyConfig,
    GapTrack,
    Movers,
    blobs,
    crossing_gap,
    standing_cap_mps,
    stoppable_mps,
)

CFG = EmergencyConfig()
STRAIGHT = np.array([[0.0, 0.0], [1.0, 0.0]])


def test_stoppable_speed_solves_reaction_plus_braking_distance():
    for free, a, r in ((10.0, 4.0, 0.2), (0.3, 6.0, 0.0), (50.0, 2.0, 1.0)):
        v = stoppable_mps(free, a, r)
        assert v * r + v * v / (2 * a) == pytest.approx(free)
    assert stoppable_mps(0.0, 4.0, 0.2) == 0.0 and stoppable_mps(-1.0, 4.0, 0.2) == 0.0
    assert standing_cap_mps(CFG.gap_m, CFG) == 0.0


def _follow(lead_speed, lead_decel, ego_speed=15.0, gap=20.0, scans=8, dt=0.1):
    """A track of a lead `gap` m ahead at `lead_speed` slowing at `lead_decel`, ego steady."""
    track = GapTrack()
    for k in range(scans):
        track = track.update(gap, ego_speed, k * dt)
        gap += (lead_speed - ego_speed) * dt
        lead_speed = max(lead_speed - lead_decel * dt, 0.0)
    return track


def test_the_track_learns_the_lead_speed_and_its_braking():
    steady = _follow(15.0, 0.0)
    assert steady.speed_mps == pytest.approx(15.0, abs=1e-6) and steady.decel_mps2 < 1e-6
    braking = _follow(15.0, 8.0)
    assert braking.speed_mps < 11.0 and braking.decel_mps2 > 5.0


def test_a_jump_in_the_gap_is_a_new_return_of_unknown_speed():
    track = GapTrack().update(20.0, 10.0, 0.0).update(19.0, 10.0, 0.1)
    assert track.speed_mps == pytest.approx(0.0)
    assert track.update(12.0, 10.0, 0.2).speed_mps is None  # nearer by more than the travel
    assert track.update(21.5, 10.0, 0.2).speed_mps is None  # farther by more than 1 m
    assert track.update(math.inf, 10.0, 0.2).speed_mps is None


def test_the_cap_leaves_steady_following_alone_and_brakes_for_a_braking_lead():
    cap, full = _follow(15.0, 0.0).cap_mps(15.0, 0.7, CFG)
    assert cap > 15.0 and not full
    cap, full = _follow(15.0, 8.0).cap_mps(15.0, 0.7, CFG)
    assert cap < 15.0 and full
    # a return seen once: full braking only when even emergency_mps2 would not stop in time
    assert GapTrack().update(40.0, 15.0, 0.0).cap_mps(15.0, 0.0, CFG) == (math.inf, False)
    cap, full = GapTrack().update(12.0, 15.0, 0.0).cap_mps(15.0, 0.0, CFG)
    assert full and cap == 0.0


def _ring(cx, cy, r, n=24):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)


def test_blobs_keep_pedestrian_sized_clusters_and_drop_a_car():
    ped = _ring(10.0, 3.0, 0.25)
    car = np.array([[x, -3.0] for x in np.arange(20.0, 24.6, 0.1)]
                   + [[20.0, y] for y in np.arange(-3.0, -1.1, 0.1)])  # an L of a car's sides
    found = blobs(np.concatenate([ped, car]), 40.0, 2.0)
    assert found.shape == (1, 2) and np.allclose(found[0], [10.0, 3.0], atol=0.05)
    assert blobs(np.zeros((0, 2)), 40.0, 2.0).shape == (0, 2)
    assert blobs(np.array([[-3.0, 0.0], [60.0, 0.0]]), 40.0, 2.0).shape == (0, 2)


def test_movers_get_a_velocity_and_the_crossing_forecast_meets_the_ego():
    movers = Movers()
    for k in range(3):  # a pedestrian 3 m right, 14 m ahead, walking left at 2 m/s
        movers = movers.update(np.array([[14.0, 3.0 - 0.2 * k]]), 0.1 * k)
    assert movers.seen.tolist() == [3] and np.allclose(movers.vel, [[0.0, -2.0]])
    # world frame = ego frame here (ego at the origin, heading 0)
    gap = crossing_gap(movers, np.zeros(2), 0.0, 10.0, STRAIGHT, 2.45, 1.5, CFG)
    assert gap == pytest.approx(14.0 - 2.45, abs=0.3)
    # the same walker going away from the path, or the ego far too slow to meet it, a mover
    # already on the path (the gap track's) or one standing: none
    away = Movers(movers.xy, -movers.vel, movers.seen, movers.t_s)
    assert crossing_gap(away, np.zeros(2), 0.0, 10.0, STRAIGHT, 2.45, 1.5, CFG) == math.inf
    assert crossing_gap(movers, np.zeros(2), 0.0, 0.5, STRAIGHT, 2.45, 1.5, CFG) == math.inf
    ahead = Movers(np.array([[10.0, 0.0]]), np.array([[-3.0, 0.0]]), movers.seen, movers.t_s)
    assert crossing_gap(ahead, np.zeros(2), 0.0, 10.0, STRAIGHT, 2.45, 1.5, CFG) == math.inf
    standing = Movers(movers.xy, np.zeros((1, 2)), movers.seen, movers.t_s)
    assert crossing_gap(standing, np.zeros(2), 0.0, 10.0, STRAIGHT, 2.45, 1.5, CFG) == math.inf


def test_a_blob_far_from_every_mover_starts_a_new_one():
    movers = Movers().update(np.array([[10.0, 0.0]]), 0.0).update(np.array([[14.0, 0.0]]), 0.1)
    assert movers.seen.tolist() == [1] and np.allclose(movers.vel, 0.0)
