"""Road paint and ground strips of a map, shared by the top-down view and the cameras:
crosswalk stripes, lane lines (solid / dashed, white / yellow) and bands along polylines."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import LineType

from sim.geometry import lateral
from sim.map import Map
from sim.types import LaneKind

DASH_PERIOD = 6  # points (about 1 m apart) from one dash start to the next
DASH_POINTS = 4  # points a dash spans


def band(pts: np.ndarray, width: float) -> np.ndarray:
    """The polygon (2K, 2) of a strip `width` m wide centred on the polyline pts (K, 2)."""
    d = np.empty_like(pts)  # the direction at each point (np.gradient's, times 2 inside)
    d[0], d[-1] = pts[1] - pts[0], pts[-1] - pts[-2]
    d[1:-1] = pts[2:] - pts[:-2]
    lat = lateral(np.arctan2(d[:, 1], d[:, 0])) * width / 2
    return np.concatenate([pts - lat, (pts + lat)[::-1]])


def crosswalk_stripes(m: Map, stripe_m: float = 0.5, pitch_m: float = 1.0) -> list[np.ndarray]:
    """Zebra stripes (4, 2) of every crosswalk: `stripe_m` wide every `pitch_m` across it."""
    out = []
    for cw in m.crosswalks:
        a, b = cw.ends
        d = (b - a) / max(np.linalg.norm(b - a), 1e-6)
        mid = cw.polygon.mean(axis=0)
        along = cw.polygon[1] - cw.polygon[0]
        u = along / max(np.linalg.norm(along), 1e-6)
        h = d * stripe_m / 2
        for k in range(int(np.linalg.norm(b - a) / pitch_m)):
            c = a + d * (k + 0.5) * pitch_m
            c = c + np.dot(mid - c, u) * u
            out.append(np.stack([c - h - along / 2, c - h + along / 2, c + h + along / 2,
                                 c + h - along / 2]))
    return out


@dataclass(frozen=True)
class LaneLine:
    """One painted line along a lane edge: points (K, 2) m, dashed or solid, yellow (the
    centre line of a two-way road) or white."""

    points: np.ndarray
    dashed: bool
    yellow: bool

    def dashes(self) -> list[np.ndarray]:
        """The painted pieces: the whole line, or one (DASH_POINTS, 2) piece per dash."""
        if not self.dashed:
            return [self.points]
        return [self.points[k:k + DASH_POINTS]
                for k in range(0, len(self.points) - DASH_POINTS + 1, DASH_PERIOD)]


def lane_lines(m: Map, inset_m: float = 0.0) -> list[LaneLine]:
    """The lines on both edges of every lane outside junctions, `inset_m` inside the edge."""
    lt = m.lanes
    out = []
    for i in range(len(lt)):
        if lt.junction[i] >= 0:
            continue
        pts = lt.polyline(i)
        left, right = m.network.get_lane(lt.network_index[i]).line_types
        hd = lt.point_heading[lt.start[i]: lt.start[i] + lt.count[i]]
        for kind, sign in ((left, -1.0), (right, 1.0)):
            if kind == LineType.NONE:
                continue
            edge = pts + sign * (lt.width[i] / 2 - inset_m) * lateral(hd)
            yellow = sign < 0 and lt.left[i] < 0 and lt.kind[i] == LaneKind.DRIVING
            out.append(LaneLine(edge, kind == LineType.STRIPED, bool(yellow)))
    return out
