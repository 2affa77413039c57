"""The corridor along a planned path (agent.corridor): arc lengths, the box, the cut-off."""

from __future__ import annotations

import numpy as np
import pytest

from agent.corridor import on_path, path_arc


def test_on_path_is_the_straight_box_on_a_straight_path_and_bends_with_the_path():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-10.0, 10.0, (4000, 2))
    box = (pts[:, 0] > 2.3) & (pts[:, 0] < 7.3) & (np.abs(pts[:, 1]) < 1.25)
    assert box.sum() > 50
    for path in (np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 0.0], [0.0, 0.0]]),
                 np.array([[0.0, 0.0], [3.0, 0.0], [10.0, 0.0]])):
        assert np.array_equal(on_path(pts, path, 2.3, 5.0, 1.25), box)
    bend = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 10.0]])  # a right angle 3 m ahead
    got = on_path(np.array([[4.5, 0.0], [3.5, 2.0], [3.0, 4.0], [3.0, 7.5]]), bend, 2.3, 5.0,
                  1.0)
    assert got.tolist() == [False, True, True, False]
    assert on_path(np.zeros((0, 2)), bend, 2.3, 5.0, 1.0).shape == (0,)


def test_path_arc_measures_along_the_path_and_runs_on_past_its_end():
    bend = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 10.0]])
    arc = path_arc(np.array([[2.0, 0.5], [3.5, 5.0], [9.0, 0.0], [3.0, 20.0]]), bend, 1.0)
    assert arc[:2].tolist() == pytest.approx([2.0, 8.0]) and arc[2] == np.inf
    assert arc[3] == pytest.approx(23.0)  # the last segment runs on


def test_a_cut_off_arc_only_drops_what_lies_beyond_it():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-30.0, 30.0, (5000, 2))
    for _ in range(20):
        path = np.concatenate([np.zeros((1, 2)), np.cumsum(rng.normal(1.0, 1.0, (8, 2)), 0)])
        full = path_arc(pts, path, 1.5)
        for cut in (3.0, 12.0, 40.0):
            want = np.where(full <= cut, full, np.inf)
            assert np.array_equal(path_arc(pts, path, 1.5, cut), want)
