"""The corridor along a planned path: which points (LiDAR returns, forecast positions) lie in
the box that the ego sweeps along a polyline, and at what arc length. Shared by the creep box
and the emergency brake of agent.driver."""

from __future__ import annotations

import math

import numpy as np


def path_arc(points: np.ndarray, path: np.ndarray, half_width_m: float,
             max_arc_m: float = math.inf) -> np.ndarray:
    """The arc length (m) along the polyline `path` (K, 2), K >= 2, of each of `points`
    (N, 2) that lies within `half_width_m` of it, inf for the others and for arcs beyond
    `max_arc_m` (all in one frame): a point's arc length is that of its nearest foot on the
    path, measured from the path's first point. Beyond its last point the path goes straight
    on along its last segment. Segments shorter than 1 mm are dropped (a path of none is
    straight along +x). With a finite `max_arc_m` only the points near the path's first
    `max_arc_m` are measured (a LiDAR scan is mostly far from it). (N,) float."""
    seg = np.diff(path, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-3
    a, seg, seg_len = path[:-1][keep], seg[keep], seg_len[keep]
    if not len(seg):
        a, seg, seg_len = path[:1], np.array([[1.0, 0.0]]), np.ones(1)
    unit = seg / seg_len[:, None]
    arc0 = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    out = np.full(len(points), np.inf)
    near = np.ones(len(points), bool)
    if math.isfinite(max_arc_m):  # the bounding box of the path's first max_arc_m
        ends = np.concatenate([a, a[-1:] + unit[-1:] * max(max_arc_m - arc0[-1], 0.0)])
        lo, hi = ends.min(axis=0) - half_width_m, ends.max(axis=0) + half_width_m
        near = np.all((points >= lo) & (points <= hi), axis=1)
    rel = points[near][:, None, :] - a[None]  # (n, S, 2)
    hi_along = np.append(seg_len[:-1], np.inf)  # the last segment runs on
    along = np.clip((rel * unit[None]).sum(-1), 0.0, hi_along[None])  # (n, S)
    off = rel - along[..., None] * unit[None]
    dist = np.hypot(off[..., 0], off[..., 1])
    k = np.argmin(dist, axis=1) if len(rel) else np.zeros(0, np.int64)
    rows = np.arange(len(rel))
    arc = arc0[k] + along[rows, k]
    out[near] = np.where((dist[rows, k] < half_width_m) & (arc <= max_arc_m), arc, np.inf)
    return out


def on_path(points: np.ndarray, path: np.ndarray, start_m: float, length_m: float,
            half_width_m: float) -> np.ndarray:
    """Which `points` (N, 2) lie in the box swept along the polyline `path` (K, 2): within
    `half_width_m` of it, at arc lengths (`path_arc`) between `start_m` and `start_m +
    length_m` from its first point. (N,) bool."""
    arc = path_arc(points, path, half_width_m, start_m + length_m)
    return (arc > start_m) & (arc < start_m + length_m)


__all__ = ["on_path", "path_arc"]
