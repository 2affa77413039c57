"""Ray-cast LiDAR: a spinning multi-channel scanner against the ground, actors and props.

Frames. World: x, y as highway-env, z up, headings from +x towards +y. Sensor (and ego): x
forward, y to the right, z up (CARLA's convention). Both are left-handed in the same way, so a
planar heading rotation maps one onto the other: a sensor-frame vector (x, y) points along
x * (cos h, sin h) + y * (-sin h, cos h) in the world, h the sensor's world heading.

Geometry. The ground is the plane z = 0. Every obstacle is an oriented box standing on the ground:
centre (K, 2) m, yaw (K,) rad, half length / half width (K,) m, height (K,) m. Actors are boxes of
their length / width / height (the ego excluded), buildings and parked cars boxes of their size,
poles and trees boxes of their footprint (a 0.3 m pole or a 1.2 m canopy column).

Method. For a level mount (roll = pitch = 0; the default) the rays form a grid of channels x
columns, and each box is tested only against the columns its footprint spans in azimuth and the
channels whose elevation can reach it (from its nearest / farthest horizontal distance and its
height); all (box, ray) pairs of all boxes are then slab-tested at once in each box's local frame,
with the ray parametrised by horizontal distance. A tilted mount falls back to testing every ray
against every box in range, in chunks. The nearest hit of each ray wins (ground included); rays
with no hit within `range_m` are dropped.

Intensity. ``I = max(cos(theta), 0.05) * exp(-0.004 * d)``: theta the angle between the ray and
the hit face's normal (the ground's normal is +z), d the range in m, 0.004 / m CARLA's default
atmospheric attenuation rate. I lies in (0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

ATTENUATION_PER_M = 0.004  # CARLA's default lidar atmosphere_attenuation_rate
MIN_COS_INCIDENCE = 0.05
_CHUNK_PAIRS = 400_000  # (box, ray) pairs per slab-test batch


@dataclass(frozen=True)
class LidarSpec:
    """A spinning LiDAR mounted on the ego.

    Mount x, y, z in m in the ego frame (x forward, y right, z up; z from the ground), roll /
    pitch / yaw in degrees (yaw from +x towards +y). `channels` rows spread evenly from
    `lower_fov_deg` to `upper_fov_deg` (the first row lowest); one turn of
    `round(360 / horizontal_resolution_deg)` columns, or `points_per_channel` if given.
    """

    id: str = "LIDAR_TOP"
    x: float = -0.39
    y: float = 0.0
    z: float = 1.84
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    channels: int = 32
    range_m: float = 85.0
    upper_fov_deg: float = 10.0
    lower_fov_deg: float = -30.0
    horizontal_resolution_deg: float = 0.4
    points_per_channel: int | None = None

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"LidarSpec {self.id!r}: {name}={getattr(self, name)!r} {why}")

        if int(self.channels) != self.channels or self.channels < 1:
            raise bad("channels", "must be an integer >= 1")
        if not (self.range_m > 0 and math.isfinite(self.range_m)):
            raise bad("range_m", "must be a finite number > 0")
        if not -90.0 <= self.lower_fov_deg <= 90.0:
            raise bad("lower_fov_deg", "must lie in [-90, 90]")
        if not -90.0 <= self.upper_fov_deg <= 90.0:
            raise bad("upper_fov_deg", "must lie in [-90, 90]")
        if self.upper_fov_deg < self.lower_fov_deg:
            raise ValueError(f"LidarSpec {self.id!r}: upper_fov_deg={self.upper_fov_deg!r} must be"
                             f" >= lower_fov_deg={self.lower_fov_deg!r}")
        if self.channels > 1 and self.upper_fov_deg == self.lower_fov_deg:
            raise bad("upper_fov_deg", "must exceed lower_fov_deg when channels > 1")
        if self.points_per_channel is not None:
            if int(self.points_per_channel) != self.points_per_channel or \
                    self.points_per_channel < 1:
                raise bad("points_per_channel", "must be an integer >= 1 (or None)")
        elif not 0 < self.horizontal_resolution_deg <= 360:
            raise bad("horizontal_resolution_deg", "must lie in (0, 360]")
        if self.z <= 0:
            raise bad("z", "must be above the ground (> 0 m)")

    @property
    def columns(self) -> int:
        """Rays per channel in one turn."""
        if self.points_per_channel is not None:
            return int(self.points_per_channel)
        return max(round(360.0 / self.horizontal_resolution_deg), 1)

    @property
    def elevations_rad(self) -> np.ndarray:
        """(channels,) elevation of each channel, rad, ascending."""
        if self.channels == 1:
            return np.array([math.radians(self.lower_fov_deg)])
        return np.radians(np.linspace(self.lower_fov_deg, self.upper_fov_deg, self.channels))

    @property
    def azimuths_rad(self) -> np.ndarray:
        """(columns,) azimuth of each column in the sensor frame, rad, in [0, 2 pi)."""
        return np.arange(self.columns) * (2 * np.pi / self.columns)

    @property
    def level(self) -> bool:
        return self.roll == 0 and self.pitch == 0

    def rotation(self) -> np.ndarray:
        """(3, 3) sensor-to-ego rotation: columns are the sensor's x, y, z axes in the ego frame.

        R = Rz(yaw) @ Ry(pitch) @ Rx(roll); positive pitch lifts the nose (+x towards +z),
        positive roll lowers the right side (+y towards -z), positive yaw turns right.
        """
        r, p, y = (math.radians(v) for v in (self.roll, self.pitch, self.yaw))
        rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
        ry = np.array([[math.cos(p), 0, -math.sin(p)], [0, 1, 0], [math.sin(p), 0, math.cos(p)]])
        rx = np.array([[1, 0, 0], [0, math.cos(r), math.sin(r)], [0, -math.sin(r), math.cos(r)]])
        return rz @ ry @ rx


@dataclass(frozen=True)
class Boxes:
    """Obstacles as oriented boxes on the ground. K rows.

    center (K, 2) m world; yaw (K,) rad; half_length / half_width (K,) m; height (K,) m.
    """

    center: np.ndarray
    yaw: np.ndarray
    half_length: np.ndarray
    half_width: np.ndarray
    height: np.ndarray

    def __len__(self) -> int:
        return len(self.yaw)

    @staticmethod
    def empty() -> Boxes:
        z = np.zeros(0)
        return Boxes(np.zeros((0, 2)), z, z, z, z)

    @staticmethod
    def concat(parts: list[Boxes]) -> Boxes:
        names = Boxes.__dataclass_fields__
        return Boxes(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names})


@dataclass(frozen=True)
class SensorPose:
    """Sensor position in the world: x, y m, z m above the ground, heading rad (world yaw of
    the mount's forward axis before roll / pitch)."""

    x: float
    y: float
    z: float
    heading: float


def sensor_pose(ego_xy: np.ndarray, ego_heading: float, spec: LidarSpec) -> SensorPose:
    """World pose of `spec`'s mount on an ego at `ego_xy` (2,) m heading `ego_heading` rad.

    The returned heading is the ego's (the mount's yaw, roll and pitch are applied to the rays).
    """
    c, s = math.cos(ego_heading), math.sin(ego_heading)
    return SensorPose(float(ego_xy[0] + c * spec.x - s * spec.y),
                      float(ego_xy[1] + s * spec.x + c * spec.y), float(spec.z), float(ego_heading))


def _cull(pose: SensorPose, boxes: Boxes, range_m: float) -> Boxes:
    """Boxes whose footprint may come within `range_m` (horizontal) of the sensor."""
    if len(boxes) == 0:
        return boxes
    d = np.hypot(boxes.center[:, 0] - pose.x, boxes.center[:, 1] - pose.y)
    reach = np.hypot(boxes.half_length, boxes.half_width)
    keep = (d - reach < range_m) & (boxes.height > 0)
    return Boxes(boxes.center[keep], boxes.yaw[keep], boxes.half_length[keep],
                 boxes.half_width[keep], boxes.height[keep])


def _slab(ox: np.ndarray, oy: np.ndarray, oz: float | np.ndarray, ux: np.ndarray, uy: np.ndarray,
          uz: np.ndarray, hx: np.ndarray, hy: np.ndarray, h: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Slab test of rays o + t u against boxes [-hx, hx] x [-hy, hy] x [0, h] (box frame).

    All arguments broadcast to (P,). Returns t_enter (P,) (inf on a miss or when the origin
    lies inside) and the entry face (P,) int8: 0 an x face, 1 a y face, 2 the top / bottom.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ix, iy, iz = 1.0 / ux, 1.0 / uy, 1.0 / uz
        ax = (-hx - ox) * ix
        bx = (hx - ox) * ix
        ay = (-hy - oy) * iy
        by = (hy - oy) * iy
        az = -oz * iz
        bz = (h - oz) * iz
    tx0, tx1 = np.minimum(ax, bx), np.maximum(ax, bx)
    ty0, ty1 = np.minimum(ay, by), np.maximum(ay, by)
    tz0, tz1 = np.minimum(az, bz), np.maximum(az, bz)
    t_in = np.maximum(np.maximum(tx0, ty0), tz0)
    t_out = np.minimum(np.minimum(tx1, ty1), tz1)
    face = np.where(t_in == tx0, 0, np.where(t_in == ty0, 1, 2)).astype(np.int8)
    hit = (t_in <= t_out) & (t_in > 0)
    return np.where(hit, t_in, np.inf), face


@lru_cache(maxsize=16)
def _grid(spec: LidarSpec) -> tuple[np.ndarray, ...]:
    """Per-spec ray tables of the level path: elevations, slopes, column azimuths (+cos, sin)."""
    el = spec.elevations_rad
    az = spec.azimuths_rad + math.radians(spec.yaw)
    return el, np.tan(el), az, np.cos(az), np.sin(az)


def _scan_level(pose: SensorPose, boxes: Boxes, spec: LidarSpec) -> np.ndarray:
    el, slope, az_s, _, _ = _grid(spec)
    nch, ncol = len(el), len(az_s)
    z0 = pose.z
    col_world = az_s + pose.heading  # world azimuth of each column
    cw, sw = np.cos(col_world), np.sin(col_world)
    best = np.full(nch * ncol, np.inf)  # horizontal distance to the nearest hit, m
    face_best = np.full(nch * ncol, 3, np.int8)  # 3 = ground
    cosu = np.zeros(nch * ncol)  # |horizontal direction . face normal| for box hits

    # Ground: channels pointing down meet z = 0 at horizontal distance z0 / -slope.
    with np.errstate(divide="ignore"):
        r_ground = np.where(slope < 0, z0 / -slope, np.inf)
        inv_slope = 1.0 / slope
    best[:] = np.repeat(r_ground, ncol)

    k = len(boxes)
    if k:
        # Footprint corners relative to the sensor: azimuth span and horizontal distance bounds.
        dx = boxes.center[:, 0] - pose.x
        dy = boxes.center[:, 1] - pose.y
        cy, sy = np.cos(boxes.yaw), np.sin(boxes.yaw)
        sgn = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], float)
        lx = sgn[None, :, 0] * boxes.half_length[:, None]
        ly = sgn[None, :, 1] * boxes.half_width[:, None]
        px = dx[:, None] + lx * cy[:, None] - ly * sy[:, None]  # (K, 4)
        py = dy[:, None] + lx * sy[:, None] + ly * cy[:, None]
        # Box-frame sensor origin; sensor inside a footprint -> all columns.
        ox = -(dx * cy + dy * sy)
        oy = -(-dx * sy + dy * cy)
        inside = (np.abs(ox) <= boxes.half_length) & (np.abs(oy) <= boxes.half_width)
        a_c = np.arctan2(dy, dx)
        da = (np.arctan2(py, px) - a_c[:, None] + np.pi) % (2 * np.pi) - np.pi
        lo = a_c + da.min(1) - pose.heading - math.radians(spec.yaw)
        hi = a_c + da.max(1) - pose.heading - math.radians(spec.yaw)
        step = 2 * np.pi / ncol
        j0 = np.ceil(lo / step - 1e-9).astype(np.int64)
        j1 = np.floor(hi / step + 1e-9).astype(np.int64)
        j0 = np.where(inside, 0, j0)
        j1 = np.where(inside, ncol - 1, j1)
        # Elevation bounds (as slopes) of rays that can meet the box.
        rmin = np.maximum(np.hypot(dx, dy) - np.hypot(boxes.half_length, boxes.half_width), 0.05)
        rmin = np.where(inside, 1e-3, rmin)
        rmax = np.hypot(px, py).max(1)
        top = boxes.height - z0
        s_lo = -z0 / rmin
        s_hi = np.where(top >= 0, top / rmin, top / rmax)
        c0 = np.searchsorted(slope, s_lo - 1e-9, "left")
        c1 = np.searchsorted(slope, s_hi + 1e-9, "right")  # exclusive
        nc = np.maximum(j1 - j0 + 1, 0)
        nh = np.maximum(c1 - c0, 0)
        nc = np.where(nh > 0, nc, 0)
        q = int(nc.sum())
        if q:
            # Level 1: (box, column) pairs; the horizontal slabs depend on these only.
            qb = np.repeat(np.arange(k), nc)
            col = (j0[qb] + np.arange(q) - np.repeat(np.cumsum(nc) - nc, nc)) % ncol
            cwc, swc = cw[col], sw[col]
            cyb, syb = cy[qb], sy[qb]
            ux = cwc * cyb + swc * syb  # horizontal direction in the box frame
            uy = swc * cyb - cwc * syb
            hx, hy, oxq, oyq = boxes.half_length[qb], boxes.half_width[qb], ox[qb], oy[qb]
            with np.errstate(divide="ignore", invalid="ignore"):
                ix, iy = 1.0 / ux, 1.0 / uy
                ax, bx = (-hx - oxq) * ix, (hx - oxq) * ix
                ay, by = (-hy - oyq) * iy, (hy - oyq) * iy
            tx0, ty0 = np.minimum(ax, bx), np.minimum(ay, by)
            h_in = np.maximum(tx0, ty0)
            h_out = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
            ok = h_in <= h_out  # the column's vertical plane crosses the box
            cos_h = np.where(tx0 >= ty0, np.abs(ux), np.abs(uy))
            qi = np.flatnonzero(ok)
            nq = nh[qb[qi]]
            # Level 2: (box, column, channel) triples; only the z slab is left per triple.
            pp = int(nq.sum())
            if pp:
                rep = np.repeat(qi, nq)
                chn = c0[qb[rep]] + np.arange(pp) - np.repeat(np.cumsum(nq) - nq, nq)
                inv_s = inv_slope[chn]
                za = -z0 * inv_s
                zb = (boxes.height[qb[rep]] - z0) * inv_s
                t_in = np.maximum(h_in[rep], np.minimum(za, zb))
                t_out = np.minimum(h_out[rep], np.maximum(za, zb))
                ray = chn * ncol + col[rep]
                hit = (t_in <= t_out) & (t_in > 0)
                hit &= t_in < best[ray]
                ray, t_in, rep = ray[hit], t_in[hit], rep[hit]
                top = t_in > h_in[rep]  # entered through the top face
                np.minimum.at(best, ray, t_in)
                win = t_in == best[ray]
                ray = ray[win]
                face_best[ray] = np.where(top[win], 2, 0)
                cosu[ray] = cos_h[rep[win]]

    r = best.reshape(nch, ncol)
    sec = np.sqrt(1.0 + slope * slope)[:, None]
    rng = r * sec  # 3D range, m
    keep = rng <= spec.range_m
    ci, cj = np.nonzero(keep)
    rh = r[ci, cj]
    a = spec.azimuths_rad[cj]  # sensor-frame azimuth (the grid's columns carry + yaw)
    x = rh * np.cos(a)
    y = rh * np.sin(a)
    z = rh * slope[ci]
    d = rng[ci, cj]
    f = face_best.reshape(nch, ncol)[ci, cj]
    cos_e = 1.0 / sec[ci, 0]
    sin_e = np.abs(slope[ci]) * cos_e
    cos_inc = np.where(f >= 2, sin_e, cos_e * cosu.reshape(nch, ncol)[ci, cj])
    inten = np.maximum(cos_inc, MIN_COS_INCIDENCE) * np.exp(-ATTENUATION_PER_M * d)
    return np.stack([x, y, z, inten], axis=1).astype(np.float32)


def _scan_tilted(pose: SensorPose, boxes: Boxes, spec: LidarSpec) -> np.ndarray:
    """Any mount orientation: every ray against every box in range, chunked."""
    el, az = spec.elevations_rad, spec.azimuths_rad
    ce = np.cos(el)[:, None]
    d_s = np.stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)[:, None] * np.ones_like(az)],
                   axis=-1).reshape(-1, 3)  # sensor-frame unit directions
    rot = spec.rotation()
    d_e = d_s @ rot.T  # ego frame
    ch, sh = math.cos(pose.heading), math.sin(pose.heading)
    wx = d_e[:, 0] * ch - d_e[:, 1] * sh
    wy = d_e[:, 0] * sh + d_e[:, 1] * ch
    wz = d_e[:, 2]
    n = len(d_s)
    with np.errstate(divide="ignore"):
        best = np.where(wz < 0, pose.z / -wz, np.inf)
    cos_best = np.abs(wz).copy()
    k = len(boxes)
    if k:
        dx = boxes.center[:, 0] - pose.x
        dy = boxes.center[:, 1] - pose.y
        cy, sy = np.cos(boxes.yaw), np.sin(boxes.yaw)
        ox = -(dx * cy + dy * sy)
        oy = -(-dx * sy + dy * cy)
        per = max(_CHUNK_PAIRS // n, 1)
        for b0 in range(0, k, per):
            sl = slice(b0, b0 + per)
            ux = wx[None] * cy[sl, None] + wy[None] * sy[sl, None]
            uy = wy[None] * cy[sl, None] - wx[None] * sy[sl, None]
            t, face = _slab(ox[sl, None], oy[sl, None], pose.z, ux, uy, wz[None],
                            boxes.half_length[sl, None], boxes.half_width[sl, None],
                            boxes.height[sl, None])
            j = np.argmin(t, axis=0)
            tj = t[j, np.arange(n)]
            better = tj < best
            fj = face[j, np.arange(n)]
            cj = np.where(fj == 0, np.abs(ux[j, np.arange(n)]),
                          np.where(fj == 1, np.abs(uy[j, np.arange(n)]), np.abs(wz)))
            best = np.where(better, tj, best)
            cos_best = np.where(better, cj, cos_best)
    keep = best <= spec.range_m
    p = d_s[keep] * best[keep, None]
    inten = np.maximum(cos_best[keep], MIN_COS_INCIDENCE) * np.exp(-ATTENUATION_PER_M * best[keep])
    return np.concatenate([p, inten[:, None]], axis=1).astype(np.float32)


def lidar_scan(pose: SensorPose, boxes: Boxes, spec: LidarSpec | None = None) -> np.ndarray:
    """One full turn of `spec` from `pose` against the ground and `boxes`.

    Returns points (N, 4) float32: x, y, z in m in the sensor frame (x forward, y right, z up)
    and intensity in (0, 1]. For a level mount the points come channel by channel (lowest
    first), each in azimuth order from straight ahead turning right.
    """
    spec = spec or LidarSpec()
    near = _cull(pose, boxes, spec.range_m)
    if spec.level:
        return _scan_level(pose, near, spec)
    return _scan_tilted(pose, near, spec)


def world_boxes(world: object, skip_ids: tuple[int, ...] = (0,)) -> Boxes:
    """Boxes of every actor (but `skip_ids`, the ego by default) and every prop of `world`.

    `world` needs `.actors()` (an ActorTable) and `.map.props` (Props).
    """
    t = world.actors()  # type: ignore[attr-defined]
    keep = ~np.isin(t.id, np.asarray(skip_ids, dtype=np.int64))
    actors = Boxes(t.xy[keep].astype(float), t.heading[keep].astype(float),
                   t.length[keep] / 2.0, t.width[keep] / 2.0, t.height[keep].astype(float))
    p = world.map.props  # type: ignore[attr-defined]
    if len(p) == 0:
        return actors
    props = Boxes(p.center.astype(float), p.yaw.astype(float), p.size[:, 0] / 2.0,
                  p.size[:, 1] / 2.0, p.size[:, 2].astype(float))
    return Boxes.concat([actors, props])


def scan_world(world: object, spec: LidarSpec | None = None) -> np.ndarray:
    """`lidar_scan` from `spec`'s mount on the ego (row 0 / id 0) of `world`: (N, 4) float32."""
    spec = spec or LidarSpec()
    t = world.actors()  # type: ignore[attr-defined]
    e = t.row(0)
    pose = sensor_pose(t.xy[e], float(t.heading[e]), spec)
    return lidar_scan(pose, world_boxes(world), spec)


def lidar_topdown_png(points: np.ndarray, size_px: int = 512, range_m: float = 50.0
                      ) -> np.ndarray:
    """Bird's-eye picture of a scan: (size_px, size_px, 3) uint8 BGR, sensor at the centre,
    forward up, right to the right; `range_m` m from the centre to each edge. Colour by
    height (ground dim grey-blue, obstacles warm), brightness by intensity; a white triangle
    marks the sensor."""
    img = np.zeros((size_px, size_px, 3), np.uint8)
    if len(points):
        scale = size_px / (2.0 * range_m)
        u = (size_px / 2 + points[:, 1] * scale).astype(np.int32)
        v = (size_px / 2 - points[:, 0] * scale).astype(np.int32)
        ok = (u >= 0) & (u < size_px) & (v >= 0) & (v < size_px)
        u, v, p = u[ok], v[ok], points[ok]
        zmin = float(p[:, 2].min()) if len(p) else 0.0
        hgt = np.clip((p[:, 2] - zmin) / 3.0, 0.0, 1.0)  # 0 at the ground, 1 at 3 m up
        lum = 0.45 + 0.55 * np.clip(p[:, 3], 0.0, 1.0)
        b = (200 * (1 - hgt) + 40 * hgt) * lum
        g = (140 * (1 - hgt) + 200 * hgt) * lum
        r = (90 * (1 - hgt) + 255 * hgt) * lum
        img[v, u] = np.stack([b, g, r], axis=1).astype(np.uint8)
    c = size_px // 2
    tri = np.array([[c, c - 6], [c - 4, c + 4], [c + 4, c + 4]], np.int32)
    cv2.fillConvexPoly(img, tri, (255, 255, 255))
    return img


__all__ = ["ATTENUATION_PER_M", "Boxes", "LidarSpec", "SensorPose", "lidar_scan",
           "lidar_topdown_png", "scan_world", "sensor_pose", "world_boxes"]
