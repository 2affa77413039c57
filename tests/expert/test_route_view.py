"""Frames of the route view (expert.route_view): world <-> ego."""

from __future__ import annotations

import numpy as np

from expert.route_view import to_ego, to_world


def test_to_world_inverts_to_ego_and_x_points_along_the_heading():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-50.0, 50.0, (200, 2))
    xy, h = np.array([12.0, -3.0]), 2.2
    assert np.allclose(to_world(to_ego(pts, xy, h), xy, h), pts)
    ahead = to_world(np.array([[1.0, 0.0], [0.0, 1.0]]), xy, h)
    assert np.allclose(ahead[0] - xy, [np.cos(h), np.sin(h)])
    assert np.allclose(ahead[1] - xy, [-np.sin(h), np.cos(h)])  # y right, as the LiDAR's
