"""Planar geometry helpers: polylines, offsets, curves and oriented boxes.

World frame: x, y as highway-env uses them (y points down on its screen), z up. A heading is
measured from +x towards +y, so a positive heading change is a right turn, as CARLA's yaw.
The lateral direction of a heading h is (-sin h, cos h): the right-hand side of travel.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def polyline_length(points: np.ndarray) -> float:
    """Length (m) of a polyline of shape (K, 2)."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def resample(points: np.ndarray, spacing: float = 1.0) -> np.ndarray:
    """Resample a polyline (K, 2) to evenly spaced points, about `spacing` m apart.

    Returns (M, 2) with M = ceil(length / spacing) + 1, the ends kept exactly.
    """
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(cum[-1] / spacing - 1e-9)), 1) + 1
    s = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])], axis=1)


def headings(points: np.ndarray) -> np.ndarray:
    """Heading (rad) of each point of a polyline (K, 2): of the segment that starts there
    (the last point takes the last segment's)."""
    d = np.diff(points, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.concatenate([h, h[-1:]])


def lateral(heading: np.ndarray | float) -> np.ndarray:
    """Unit vector(s) to the right of travel for heading(s) (rad): shape (..., 2)."""
    h = np.asarray(heading, dtype=float)
    return np.stack([-np.sin(h), np.cos(h)], axis=-1)


def offset(points: np.ndarray, lateral_m: float) -> np.ndarray:
    """Shift a polyline (K, 2) by `lateral_m` to the right of travel (negative: left)."""
    d = np.gradient(points, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return points + lateral_m * lateral(h)


def bezier(p0: np.ndarray, h0: float, p1: np.ndarray, h1: float, spacing: float = 1.0
           ) -> np.ndarray:
    """Cubic Bezier from p0 (2,) m leaving at heading h0 rad to p1 arriving at heading h1,
    resampled at `spacing` m: (M, 2). The control points sit a third of the chord out along
    each heading, more for sharper turns, so quarter turns come out close to circular arcs.
    """
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    chord = float(np.linalg.norm(p1 - p0))
    turn = abs(float(wrap_angle(h1 - h0)))
    k = chord * (1.0 / 3.0 + 0.2 * turn / (np.pi / 2))
    c0 = p0 + k * np.array([np.cos(h0), np.sin(h0)])
    c1 = p1 - k * np.array([np.cos(h1), np.sin(h1)])
    t = np.linspace(0.0, 1.0, max(int(chord * 4), 8))[:, None]
    curve = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c0 + 3 * (1 - t) * t**2 * c1 + t**3 * p1
    return resample(curve, spacing)


def box_corners(center: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray
                ) -> np.ndarray:
    """Corners of oriented boxes: centers (N, 2), headings (N,), lengths / widths (N,) in m.

    Returns (N, 4, 2): front-left, front-right, rear-right, rear-left (left = -lateral).
    """
    c, s = np.cos(heading), np.sin(heading)
    fwd = np.stack([c, s], -1) * (length / 2)[:, None]
    lat = np.stack([-s, c], -1) * (width / 2)[:, None]
    return np.stack([center + fwd - lat, center + fwd + lat, center - fwd + lat,
                     center - fwd - lat], axis=1)


def segments_intersect(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray
                       ) -> np.ndarray:
    """Whether segments a0-a1 (N, 2) cross segments b0-b1 (M, 2): (N, M) bool."""
    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (
            q[..., 0] - o[..., 0])

    A0, A1 = a0[:, None], a1[:, None]
    B0, B1 = b0[None], b1[None]
    d1 = cross(A0, A1, B0)
    d2 = cross(A0, A1, B1)
    d3 = cross(B0, B1, A0)
    d4 = cross(B0, B1, A1)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def boxes_overlap(ca: np.ndarray, ha: np.ndarray, la: float | np.ndarray, wa: float | np.ndarray,
                  cb: np.ndarray, hb: np.ndarray, lb: float | np.ndarray,
                  wb: float | np.ndarray) -> np.ndarray:
    """Separating-axis test between oriented boxes A (centers (..., 2), headings (...,), lengths
    la, widths wa m) and B, everything broadcasting over the leading shapes. Returns bool.

    On each box's two axes, the centre distance is compared with the sum of the two boxes'
    half extents along it; |cos| and |sin| of the relative heading give B's extent along A's
    axes and A's along B's."""
    dx, dy = cb[..., 0] - ca[..., 0], cb[..., 1] - ca[..., 1]
    cos_a, sin_a, cos_b, sin_b = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    c = np.abs(cos_a * cos_b + sin_a * sin_b)  # |cos(hb - ha)|
    s = np.abs(cos_a * sin_b - sin_a * cos_b)  # |sin(hb - ha)|
    la2, wa2, lb2, wb2 = la / 2, wa / 2, lb / 2, wb / 2
    return ((np.abs(dx * cos_a + dy * sin_a) <= la2 + lb2 * c + wb2 * s)
            & (np.abs(dy * cos_a - dx * sin_a) <= wa2 + lb2 * s + wb2 * c)
            & (np.abs(dx * cos_b + dy * sin_b) <= lb2 + la2 * c + wa2 * s)
            & (np.abs(dy * cos_b - dx * sin_b) <= wb2 + la2 * s + wa2 * c))
