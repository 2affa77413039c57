"""Helpers shared by the map builders: smooth curves, lane-frame placement and prop clearing."""

from __future__ import annotations

import numpy as np

from sim.geometry import headings, lateral, resample
from sim.map import PointGrid, PropKind
from sim.map_builder import MapBuilder

KMH = 1 / 3.6  # m/s per km/h


def smoothstep(u: np.ndarray | float) -> np.ndarray:
    """3u^2 - 2u^3 on u clipped to [0, 1]: 0 -> 0, 1 -> 1, zero slope at both ends."""
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def sine_centerline(rng: np.random.Generator, length_m: float, min_radius_m: float,
                    curviness: float, components: int = 3) -> np.ndarray:
    """A gently curving centre line heading +x: y(x) is a sum of `components` sines.

    The amplitudes keep the curvature below `curviness / min_radius_m` (1/m) everywhere
    (curviness in [0, 1]). Returns (M, 2) m, resampled at 1 m, starting at the origin.
    """
    x = np.arange(0.0, length_m + 1.0, 1.0)
    y = np.zeros_like(x)
    for _ in range(components):
        lam = float(rng.uniform(500.0, 1500.0))
        share = float(rng.uniform(0.5, 1.0)) / components
        amp = curviness * share * lam**2 / (4 * np.pi**2 * min_radius_m)
        y += amp * np.sin(2 * np.pi * x / lam + float(rng.uniform(0, 2 * np.pi)))
    pts = np.stack([x, y - y[0]], axis=1)
    return resample(pts, 1.0)


def heading_profile_line(start: np.ndarray, h0: float, length_m: float, bend_rad: float,
                         straight_m: float = 30.0) -> np.ndarray:
    """A road leaving `start` (2,) m at heading `h0` rad: straight for `straight_m`, then its
    heading turns smoothly by `bend_rad` over the rest of `length_m`. Returns (M, 2) m."""
    t = np.arange(0.0, length_m + 1.0, 1.0)
    h = h0 + bend_rad * smoothstep((t - straight_m) / max(length_m - straight_m, 1.0))
    steps = np.stack([np.cos(h[:-1]), np.sin(h[:-1])], axis=1)
    return np.asarray(start, float) + np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])


def along(centerline: np.ndarray, s: np.ndarray, d: np.ndarray | float) -> np.ndarray:
    """World points at arc lengths `s` (N,) m and right offsets `d` (N,) m of a dense
    `centerline` (K, 2). Returns (N, 2) m."""
    seg = np.linalg.norm(np.diff(centerline, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.asarray(s, float)
    xy = np.stack([np.interp(s, cum, centerline[:, 0]), np.interp(s, cum, centerline[:, 1])], 1)
    h = headings(centerline)
    hs = np.interp(s, cum, np.unwrap(h))
    return xy + np.asarray(d, float)[..., None] * lateral(hs)


def clear_props(b: MapBuilder, margin_m: float = 1.0) -> None:
    """Drop props (other than parked cars) whose footprint comes within `margin_m` of a lane's
    edge. Call after all lanes exist."""
    if not b.props or not b.lanes:
        return
    pts = np.concatenate([ln.polyline for ln in b.lanes])
    half_w = np.concatenate([np.full(len(ln.polyline), ln.width / 2) for ln in b.lanes])
    grid = PointGrid(pts, np.arange(len(pts)), cell_m=16.0)
    keep = []
    for prop in b.props:
        kind, cx, cy, length, width = prop[:5]
        if kind == PropKind.PARKED_CAR:
            keep.append(prop)
            continue
        xy = np.array([cx, cy])
        radius = 0.5 * float(np.hypot(length, width))
        near = grid.near(xy)
        if len(near):
            dist = np.linalg.norm(pts[near] - xy, axis=1) - half_w[near]
            if float(dist.min()) < radius + margin_m:
                continue
        keep.append(prop)
    b.props[:] = keep
