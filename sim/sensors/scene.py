"""A sensor snapshot of a world and the 3D geometry cameras (and LiDAR) see.

Static geometry is built once per map and cached: ground polygons (class ids and colours, drawn
in layer order into a ground texture), and one-sided convex faces (quads of boxes: buildings,
trees, poles, parked cars, traffic-light poles / arms / housings; octagonal panels: lamps and
stop signs). Each frame adds the faces of the actors. All faces are numpy arrays, so a camera
transforms, culls and projects every face in one vectorised pass (see `sim.sensors.raster`).

World frame: x, y as highway-env (y down on the top-down picture), z up, metres.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from sim.actors import ActorTable
from sim.geometry import lateral
from sim.map import Map, PropKind
from sim.markings import band, crosswalk_stripes, lane_lines
from sim.sensors.semantic import SemanticClass as S
from sim.types import ActorKind, LaneKind, Role

# ---- colours (RGB) ------------------------------------------------------------------------
GROUND_RGB = {
    "terrain": (84, 112, 70), "road": (86, 86, 90), "junction": (90, 90, 93),
    "bike": (70, 112, 88), "parking": (76, 76, 80), "sidewalk": (160, 158, 152),
    "white": (228, 228, 224), "yellow": (226, 190, 40),
}
CAR_RGB = np.array([
    (200, 30, 30), (30, 60, 170), (225, 225, 225), (25, 25, 28), (150, 150, 155), (40, 120, 60),
    (230, 170, 20), (120, 30, 110), (90, 60, 40), (20, 140, 170), (240, 110, 20), (60, 70, 80),
], float)
SHIRT_RGB = np.array([(200, 40, 40), (40, 90, 190), (230, 200, 60), (40, 150, 80),
                      (230, 230, 230), (120, 60, 140), (240, 130, 40), (30, 30, 30)], float)
TROUSER_RGB = np.array([(40, 45, 70), (30, 30, 30), (90, 80, 60), (70, 70, 75)], float)
SKIN_RGB = np.array([(235, 195, 160), (200, 150, 110), (140, 95, 65), (90, 60, 40)], float)
FACADE_RGB = np.array([(150, 130, 115), (170, 160, 140), (120, 110, 105), (185, 175, 160),
                       (140, 85, 70), (110, 120, 130), (200, 190, 170), (95, 95, 100)], float)
GLASS_RGB = (45, 55, 70)
LAMP_LIT = np.array([(255, 40, 30), (255, 200, 30), (40, 255, 110)], float)  # red yellow green
LAMP_DIM = np.array([(70, 25, 22), (70, 58, 18), (18, 60, 32)], float)
SUN_XY = np.array([0.55, -0.83])  # horizontal direction towards the sun (shading only)

# box face corner indices (bottom ring FL FR RR RL = 0..3, top ring 4..7) and normal ids
BOX_FACES = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7],
                      [0, 1, 2, 3]])
PANEL_K = 8  # vertices of a panel (an octagon)


@dataclass(frozen=True)
class FaceSet:
    """F one-sided planar convex faces with K vertices each.

    verts (F, K, 3) m world; normal (F, 3) unit, pointing to the side they are seen from;
    offset (F,) m normal . (a vertex): the face is seen from points p with normal . p > offset;
    rgb (F, 3) float32 shaded colour; cls (F,) uint8 SemanticClass; group (F,) int64 index
    into the owning `Groups` (painter's order is by group, then rank); rank (F,) int8 drawing
    order inside a group; emissive (F,) bool (lamps: not darkened at night); detail (F,)
    bool: small parts a camera may skip far away (chassis, vehicle lamps by day, tree tops);
    light (F,) int64 traffic-light id whose state colours the face (-1 none) and lamp (F,)
    int8 which lamp (0 red, 1 yellow, 2 green); nverts (F,) int8 the real vertex
    count (faces padded to a larger K repeat their last vertex).
    """

    verts: np.ndarray
    normal: np.ndarray
    offset: np.ndarray
    rgb: np.ndarray
    cls: np.ndarray
    group: np.ndarray
    rank: np.ndarray
    emissive: np.ndarray
    detail: np.ndarray
    light: np.ndarray
    lamp: np.ndarray
    nverts: np.ndarray

    def __len__(self) -> int:
        return len(self.cls)

    @staticmethod
    def empty(k: int) -> FaceSet:
        return FaceSet(np.zeros((0, k, 3)), np.zeros((0, 3)), np.zeros(0),
                       np.zeros((0, 3), np.float32), np.zeros(0, np.uint8),
                       np.zeros(0, np.int64), np.zeros(0, np.int8), np.zeros(0, bool),
                       np.zeros(0, bool), np.zeros(0, np.int64), np.zeros(0, np.int8),
                       np.zeros(0, np.int8))

    @staticmethod
    def concat(parts: list[FaceSet]) -> FaceSet:
        names = FaceSet.__dataclass_fields__
        return FaceSet(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in names})

    def take(self, idx: np.ndarray) -> FaceSet:
        return FaceSet(**{k: getattr(self, k)[idx] for k in FaceSet.__dataclass_fields__})

    def padded(self, k: int = 8) -> FaceSet:
        """The same faces with K = k vertices (the last vertex repeated), so that faces of
        different vertex counts share one array."""
        kk = self.verts.shape[1]
        if kk == k:
            return self
        idx = np.minimum(np.arange(k), kk - 1)
        d = {n: getattr(self, n) for n in FaceSet.__dataclass_fields__}
        d["verts"] = self.verts[:, idx]
        return FaceSet(**d)


@dataclass(frozen=True)
class Groups:
    """G objects as oriented ground footprints (for painter's ordering): xy (G, 2) m,
    yaw (G,) rad, half (G, 2) half length / width m; and bounding spheres of their faces
    (for culling): sphere (G, 4) centre x, y, z and radius m."""

    xy: np.ndarray
    yaw: np.ndarray
    half: np.ndarray
    sphere: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.yaw)

    @staticmethod
    def concat(parts: list[Groups]) -> Groups:
        return Groups(*(np.concatenate([getattr(p, k) for p in parts])
                        for k in ("xy", "yaw", "half", "sphere")))

    def with_spheres(self, faces: list[FaceSet]) -> Groups:
        """These groups with bounding spheres of the given faces' vertices."""
        lo = np.full((len(self), 3), np.inf)
        hi = np.full((len(self), 3), -np.inf)
        for fs in faces:
            if len(fs):
                g = np.repeat(fs.group, fs.verts.shape[1])
                v = fs.verts.reshape(-1, 3)
                np.minimum.at(lo, g, v)
                np.maximum.at(hi, g, v)
        empty = ~np.isfinite(lo[:, 0])
        lo[empty], hi[empty] = 0.0, 0.0
        sph = np.concatenate([(lo + hi) / 2, np.linalg.norm(hi - lo, axis=1)[:, None] / 2], 1)
        return Groups(self.xy, self.yaw, self.half, sph)

    @functools.cached_property
    def axes(self) -> np.ndarray:
        """(2, G) cos and sin of the yaws (computed once: every camera of a frame uses them)."""
        return np.stack([np.cos(self.yaw), np.sin(self.yaw)])

    def local(self, p: np.ndarray, sel: np.ndarray | None = None) -> np.ndarray:
        """(2, G) the point p (2,) m in each footprint's frame (rows: along, across m); with
        `sel` (n,) group indices, in those footprints' frames only ((2, n))."""
        xy, (c, s) = (self.xy, self.axes) if sel is None else (self.xy[sel], self.axes[:, sel])
        d = p[None, :2] - xy
        dx, dy = d[:, 0], d[:, 1]
        return np.stack([dx * c + dy * s, dy * c - dx * s])

    def distance(self, p: np.ndarray, sel: np.ndarray | None = None) -> np.ndarray:
        """Ground distance (G,) m from the point p (2,) to each footprint (0 inside); with
        `sel` (n,) group indices, to those footprints only ((n,))."""
        return footprint_distance(self.local(p, sel), self.half if sel is None else self.half[sel])


def footprint_distance(loc: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(n,) m: distance from points given in n footprints' frames, loc (2, n) m (along,
    across), to those footprints of half extents half (n, 2) m (0 inside)."""
    a, b = np.abs(loc) - half.T
    return np.hypot(np.maximum(a, 0.0), np.maximum(b, 0.0))


# ---- face builders (vectorised over N objects) --------------------------------------------
def box_faces(xy: np.ndarray, yaw: np.ndarray, length: np.ndarray, width: np.ndarray,
              z0: np.ndarray, z1: np.ndarray, rgb: np.ndarray, cls: np.ndarray | int,
              group: np.ndarray, rank: int | np.ndarray = 0, emissive: bool | np.ndarray = False,
              detail: bool | np.ndarray = False) -> FaceSet:
    """The six faces of N boxes: centres xy (N, 2), yaw (N,) rad, length / width (N,) m,
    bottom / top z0, z1 (N,) m, base colours rgb (N, 3); cls / group / rank / emissive /
    detail per box (scalars broadcast). Returns F = 6N faces (K = 4)."""
    n = len(yaw)
    b = lambda v: np.broadcast_to(np.asarray(v, float), (n,))  # noqa: E731
    length, width, z0, z1 = b(length), b(width), b(z0), b(z1)
    c, s = np.cos(yaw), np.sin(yaw)
    fwd = np.stack([c, s], -1)
    lat = np.stack([-s, c], -1)
    f, w = fwd * (length / 2)[:, None], lat * (width / 2)[:, None]
    ring = np.stack([xy + f - w, xy + f + w, xy - f + w, xy - f - w], 1)  # (N, 4, 2)
    corners = np.empty((n, 8, 3))
    corners[:, :4, :2] = ring
    corners[:, 4:, :2] = ring
    corners[:, :4, 2] = z0[:, None]
    corners[:, 4:, 2] = z1[:, None]
    verts = corners[:, BOX_FACES]  # (N, 6, 4, 3)
    normal = np.zeros((n, 6, 3))
    normal[:, 0, 0], normal[:, 0, 1] = c, s
    normal[:, 1, 0], normal[:, 1, 1] = -s, c
    normal[:, 2, 0], normal[:, 2, 1] = -c, -s
    normal[:, 3, 0], normal[:, 3, 1] = s, -c
    normal[:, 4, 2], normal[:, 5, 2] = 1.0, -1.0
    shade = np.where(normal[..., 2] > 0.5, 1.0, np.where(normal[..., 2] < -0.5, 0.45, 0.62 + 0.3
                     * np.maximum(0.0, normal[..., 0] * SUN_XY[0] + normal[..., 1] * SUN_XY[1])))
    em = np.broadcast_to(np.asarray(emissive, bool), (n,))
    shade = np.where(em[:, None], 1.0, shade)
    col = np.broadcast_to(np.asarray(rgb, float).reshape(-1, 3), (n, 3))[:, None, :] * shade[
        ..., None]
    return _faceset(verts.reshape(-1, 4, 3), normal.reshape(-1, 3), col.reshape(-1, 3), cls,
                    group, rank, em, detail, 6)


def panel_faces(center: np.ndarray, facing: np.ndarray, radius: np.ndarray | float,
                rgb: np.ndarray, cls: int | np.ndarray, group: np.ndarray, rank: int | np.ndarray,
                emissive: bool | np.ndarray = False, light: np.ndarray | None = None,
                lamp: np.ndarray | None = None, detail: bool | np.ndarray = False) -> FaceSet:
    """N vertical octagons: centres (N, 3) m, facing yaw (N,) rad (the side they are seen
    from), circumradius (N,) m, colours (N, 3). K = 8."""
    n = len(facing)
    r = np.broadcast_to(np.asarray(radius, float), (n,))
    nrm = np.stack([np.cos(facing), np.sin(facing), np.zeros(n)], -1)
    side = np.stack([-np.sin(facing), np.cos(facing), np.zeros(n)], -1)
    a = (np.arange(PANEL_K) + 0.5) * (2 * np.pi / PANEL_K)
    up = np.array([0.0, 0.0, 1.0])
    verts = (center[:, None, :] + r[:, None, None] * (np.cos(a)[None, :, None] * side[:, None]
             + np.sin(a)[None, :, None] * up))
    fs = _faceset(verts, nrm, np.broadcast_to(np.asarray(rgb, float).reshape(-1, 3), (n, 3)),
                  cls, group, rank, emissive, detail, 1)
    if light is not None:
        fs = FaceSet(**{**{k: getattr(fs, k) for k in FaceSet.__dataclass_fields__},
                        "light": np.asarray(light, np.int64), "lamp": np.asarray(lamp, np.int8)})
    return fs


def _faceset(verts, normal, rgb, cls, group, rank, emissive, detail, rep) -> FaceSet:
    """Faces from per-object attributes (each object owning `rep` consecutive faces)."""
    f = len(verts)
    n = f // rep

    def per_face(v, dtype):
        v = np.broadcast_to(np.asarray(v, dtype), (n,))
        return np.repeat(v, rep) if rep > 1 else v.copy()

    return FaceSet(verts=verts, normal=normal, offset=np.einsum("ij,ij->i", normal, verts[:, 0]),
                   rgb=np.asarray(rgb, np.float32), cls=per_face(cls, np.uint8),
                   group=per_face(group, np.int64), rank=per_face(rank, np.int8),
                   emissive=per_face(emissive, bool), detail=per_face(detail, bool),
                   light=np.full(f, -1, np.int64), lamp=np.zeros(f, np.int8),
                   nverts=np.full(f, verts.shape[1], np.int8))


class FaceBatch:
    """Collects boxes and panels of many kinds, then builds them in one vectorised call each
    (`build`): far fewer numpy calls per frame than one `box_faces` per part kind."""

    BOX = ("xy", "yaw", "length", "width", "z0", "z1", "rgb", "cls", "group", "rank",
           "emissive", "detail")
    PANEL = ("center", "facing", "radius", "rgb", "cls", "group", "rank", "emissive", "detail")

    def __init__(self) -> None:
        self.boxes: list[list[np.ndarray]] = []
        self.panels: list[list[np.ndarray]] = []

    @staticmethod
    def _row(n: int, vals: tuple, vec: dict[int, int]) -> list[np.ndarray]:
        out = []
        for k, v in enumerate(vals):
            width = vec.get(k)
            shape = (n, width) if width else (n,)
            a = np.asarray(v, float)
            if a.shape != shape:
                a = np.full(shape, float(a)) if a.ndim == 0 else np.broadcast_to(a, shape)
            out.append(a)
        return out

    def box(self, xy, yaw, length, width, z0, z1, rgb, cls, group, rank,
            emissive: bool = False, detail: bool = False) -> None:
        n = len(yaw)
        self.boxes.append(self._row(n, (xy, yaw, length, width, z0, z1, rgb, cls, group, rank,
                                        emissive, detail), {0: 2, 6: 3}))

    def panel(self, center, facing, radius, rgb, cls, group, rank, emissive: bool = False,
              detail: bool = False) -> None:
        n = len(facing)
        self.panels.append(self._row(n, (center, facing, radius, rgb, cls, group, rank,
                                         emissive, detail), {0: 3, 3: 3}))

    def build(self) -> list[FaceSet]:
        out = []
        if self.boxes:
            c = [np.concatenate(col) for col in zip(*self.boxes, strict=True)]
            out.append(box_faces(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7].astype(np.uint8),
                                 c[8].astype(np.int64), c[9].astype(np.int8), c[10] > 0.5,
                                 c[11] > 0.5))
        if self.panels:
            c = [np.concatenate(col) for col in zip(*self.panels, strict=True)]
            out.append(panel_faces(c[0], c[1], c[2], c[3], c[4].astype(np.uint8),
                                   c[5].astype(np.int64), c[6].astype(np.int8), c[7] > 0.5,
                                   detail=c[8] > 0.5))
        return out


def _hash_pick(ids: np.ndarray, n: int, salt: int = 0) -> np.ndarray:
    """A stable pseudo-random index in [0, n) per id (for colours)."""
    h = (np.asarray(ids, np.uint64) + np.uint64(salt)) * np.uint64(2654435761)
    return ((h >> np.uint64(7)) % np.uint64(n)).astype(np.int64)


def vehicle_faces(xy: np.ndarray, yaw: np.ndarray, length: np.ndarray, width: np.ndarray,
                  height: np.ndarray, body_rgb: np.ndarray, group: np.ndarray,
                  role: np.ndarray, batch: FaceBatch | None = None) -> list[FaceSet]:
    """Cars (chassis, body, glass cabin, head / tail lamps), trucks (role 3 or longer than
    6 m: cab and cargo box) and emergency vehicles (role 2: white, red / blue light bar).
    Adds to `batch` and returns [] when one is given, else builds the faces."""
    out = batch if batch is not None else FaceBatch()
    fwd = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    truck = (role == Role.TRUCK) | (length > 6.0)
    emerg = (role == Role.EMERGENCY) & ~truck
    body_rgb = np.where(emerg[:, None], 240.0, body_rgb)
    car = ~truck
    if car.any():
        i = np.flatnonzero(car)
        L, W, H, p, h, g = length[i], width[i], height[i], xy[i], yaw[i], group[i]
        cls = S.VEHICLE
        out.box(p, h, L * 0.9, W * 0.92, 0.0, 0.32, (22, 22, 24), cls, g, 0, detail=True)
        out.box(p, h, L, W, 0.3, 0.62 * H, body_rgb[i], cls, g, 1)
        out.box(p - fwd[i] * (0.08 * L)[:, None], h, L * 0.5, W * 0.86, 0.62 * H, H,
                np.asarray(GLASS_RGB) * 0.5 + body_rgb[i] * 0.25, cls, g, 2)
        _lamps(out, p, h, L, W, 0.48 * H, g, S.VEHICLE)
        j = np.flatnonzero(emerg[i])
        if len(j):
            for side, col in ((-1.0, (255, 30, 30)), (1.0, (40, 80, 255))):
                c = p[j] - fwd[i][j] * (0.08 * L[j])[:, None] + side * lateral(h[j]) * (
                    0.22 * W[j])[:, None]
                out.box(c, h[j], 0.35, 0.4 * W[j], H[j], H[j] + 0.16, col, cls, g[j], 3,
                        emissive=True)
    if truck.any():
        i = np.flatnonzero(truck)
        L, W, H, p, h, g = length[i], width[i], np.maximum(height[i], 2.8), xy[i], yaw[i], group[i]
        cls = S.TRUCK
        cab = p + fwd[i] * (L / 2 - 1.1)[:, None]
        cargo = p - fwd[i] * 1.15
        out.box(p, h, L * 0.95, W * 0.9, 0.0, 0.5, (22, 22, 24), cls, g, 0, detail=True)
        out.box(cab, h, 2.2, W, 0.45, 0.55 * H, body_rgb[i], cls, g, 1)
        out.box(cab + fwd[i] * 0.1, h, 2.0, W * 0.95, 0.55 * H, 0.8 * H,
                np.asarray(GLASS_RGB) * 0.6 + body_rgb[i] * 0.2, cls, g, 2)
        out.box(cargo, h, L - 2.4, W, 0.5, H, (212, 212, 206), cls, g, 1)
        _lamps(out, p, h, L, W, 0.3 * H, g, S.TRUCK)
    return [] if batch is not None else out.build()


def _lamps(out: FaceBatch, p, h, L, W, z, group, cls: int) -> None:
    """Head (front) and tail (rear) lamp panels of vehicles."""
    fwd = np.stack([np.cos(h), np.sin(h)], -1)
    lat = lateral(h)
    for sign, col, facing in ((1.0, (240, 240, 215), h), (-1.0, (210, 25, 20), h + np.pi)):
        for side in (-1.0, 1.0):
            c2 = p + fwd * (sign * (L / 2 + 0.01))[:, None] + lat * (side * 0.34 * W)[:, None]
            c3 = np.concatenate([c2, z[:, None]], -1)
            out.panel(c3, facing, 0.12, col, cls, group, 5, emissive=True, detail=True)


def person_faces(out: FaceBatch, xy: np.ndarray, yaw: np.ndarray, height: np.ndarray,
                 ids: np.ndarray, group: np.ndarray, z0: float = 0.0, cls: int = S.PEDESTRIAN,
                 legs: bool = True) -> None:
    """Pedestrians (or riders standing at z0): legs, torso (shirt colour by id), head (skin)."""
    H = height
    shirt, skin = SHIRT_RGB[_hash_pick(ids, len(SHIRT_RGB), 1)], SKIN_RGB[
        _hash_pick(ids, len(SKIN_RGB), 2)]
    trousers = TROUSER_RGB[_hash_pick(ids, len(TROUSER_RGB), 3)]
    if legs:
        out.box(xy, yaw, 0.26, 0.36, z0, z0 + 0.47 * H, trousers, cls, group, 0)
    out.box(xy, yaw, 0.3, 0.48, z0 + 0.47 * H, z0 + 0.82 * H, shirt, cls, group, 1)
    out.box(xy, yaw, 0.22, 0.22, z0 + 0.85 * H, z0 + H, skin, cls, group, 2)


def actor_faces(actors: ActorTable, group0: int) -> tuple[list[FaceSet], Groups]:
    """Faces of every actor but the ego (row 0) and one group per actor (ids group0 + row - 1)
    with footprints and bounding spheres."""
    sel = np.arange(1, len(actors))
    g = group0 + np.arange(len(sel))
    kind, xy, h = actors.kind[sel], actors.xy[sel], actors.heading[sel]
    L, W, H = actors.length[sel], actors.width[sel], actors.height[sel]
    ids, role = actors.id[sel], actors.role[sel]
    out = FaceBatch()
    veh = kind == ActorKind.VEHICLE
    if veh.any():
        i = np.flatnonzero(veh)
        vehicle_faces(xy[i], h[i], L[i], W[i], H[i], CAR_RGB[_hash_pick(ids[i], len(CAR_RGB))],
                      g[i], role[i], out)
    ped = kind == ActorKind.PEDESTRIAN
    if ped.any():
        i = np.flatnonzero(ped)
        person_faces(out, xy[i], h[i], np.clip(H[i], 1.2, 2.0), ids[i], g[i])
    bike = kind == ActorKind.BICYCLE
    if bike.any():
        i = np.flatnonzero(bike)
        out.box(xy[i], h[i], np.maximum(L[i], 1.6), 0.14, 0.05, 0.95, (35, 35, 40), S.BICYCLE,
                g[i], 0)
        person_faces(out, xy[i], h[i], np.full(len(i), 1.25), ids[i], g[i], 0.5, S.RIDER,
                     legs=False)
        out.box(xy[i], h[i], 0.3, 0.34, 0.5, 0.5 + 0.47 * 1.25, (40, 45, 70), S.RIDER, g[i], 1)
    other = kind == ActorKind.STATIC
    if other.any():
        i = np.flatnonzero(other)
        out.box(xy[i], h[i], L[i], W[i], 0.0, np.maximum(H[i], 0.5), (150, 120, 60), S.STATIC,
                g[i], 0)
    tall = np.where(kind == ActorKind.VEHICLE, np.maximum(H, np.where(
        (role == Role.TRUCK) | (L > 6.0), 2.8, 0.0)) + 0.2, np.maximum(H, 1.8))
    sphere = np.concatenate([xy, tall[:, None] / 2,
                             np.sqrt((L / 2) ** 2 + (W / 2) ** 2 + (tall / 2) ** 2)[:, None]
                             + 0.3], 1)
    groups = Groups(xy.copy(), h.copy(), np.stack([L / 2, W / 2], -1), sphere)
    return out.build(), groups


# ---- static geometry ----------------------------------------------------------------------
@dataclass(frozen=True)
class GroundPolygons:
    """Ground polygons in drawing (layer) order, packed: xyz (P, 3) m world (z = 0), polygon
    j owning rows start[j] : start[j] + count[j]; cls (G,) uint8 SemanticClass; rgb (G, 3)."""

    xyz: np.ndarray
    start: np.ndarray
    count: np.ndarray
    cls: np.ndarray
    rgb: np.ndarray

    def polygon(self, j: int) -> np.ndarray:
        return self.xyz[self.start[j]: self.start[j] + self.count[j]]

    def __len__(self) -> int:
        return len(self.cls)


@dataclass(frozen=True)
class GroundTexture:
    """The ground rasterised from above: rgba levels (full, 1/4 res) (h, w, 4) uint8, RGB and
    an opaque alpha (OpenCV warps 4-channel images about a quarter faster than 3-channel
    ones), semantic (h, w) uint8, px_per_m of level 0 and the world origin (2,) m of pixel
    (0, 0)."""

    rgba: tuple[np.ndarray, np.ndarray]
    semantic: np.ndarray
    px_per_m: float
    origin: np.ndarray


@dataclass(frozen=True)
class StaticGeometry:
    """Everything static a camera sees on one map: ground polygons and texture, static faces
    (quads K = 4 and panels K = 8, and all of them padded to K = 8 in `faces`) with their
    groups."""

    ground: GroundPolygons
    texture: GroundTexture
    quads: FaceSet
    panels: FaceSet
    groups: Groups
    faces: FaceSet


def ground_polygons(m: Map) -> GroundPolygons:
    """Sidewalks, junctions, lanes (driving / bike / parking), crosswalk stripes, lane markings
    (solid / dashed, white / yellow) and stop lines, in that drawing order."""
    polys: list[tuple[np.ndarray, int, tuple]] = []
    G = GROUND_RGB
    for sw in m.sidewalks:
        polys.append((band(sw.polyline, sw.width_m), S.SIDEWALK, G["sidewalk"]))
    for j in m.junctions:
        polys.append((j.polygon, S.ROAD, G["junction"]))
    lt = m.lanes
    kind_rgb = {LaneKind.DRIVING: G["road"], LaneKind.BIKE: G["bike"],
                LaneKind.PARKING: G["parking"]}
    for i in range(len(lt)):
        polys.append((band(lt.polyline(i), float(lt.width[i])), S.ROAD,
                      kind_rgb[LaneKind(int(lt.kind[i]))]))
    for strip in crosswalk_stripes(m):
        polys.append((strip, S.ROADLINE, G["white"]))
    for line in lane_lines(m, inset_m=0.1):
        col = G["yellow"] if line.yellow else G["white"]
        polys.extend((band(piece, 0.15), S.ROADLINE, col) for piece in line.dashes())
    for x in list(m.lights) + list(m.stop_signs):
        polys.append((band(x.stop_line, 0.45), S.ROADLINE, G["white"]))
    count = np.array([len(p) for p, _, _ in polys], np.int64)
    xy = np.concatenate([p for p, _, _ in polys])
    return GroundPolygons(np.concatenate([xy, np.zeros((len(xy), 1))], 1),
                          np.concatenate([[0], np.cumsum(count)[:-1]]), count,
                          np.array([c for _, c, _ in polys], np.uint8),
                          np.array([r for _, _, r in polys], np.uint8))


def ground_texture(m: Map, ground: GroundPolygons, max_px: float = 24e6) -> GroundTexture:
    """Rasterise the ground polygons from above at up to 10 px/m (at most `max_px` pixels and
    16000 px a side), plus a 1/4 resolution level for distant ground."""
    margin = 20.0
    lo, hi = m.bounds[0] - margin, m.bounds[1] + margin
    ext = hi - lo
    s = float(min(10.0, np.sqrt(max_px / (ext[0] * ext[1])), 16000 / ext.max()))
    w, h = (int(np.ceil(e * s)) for e in ext)
    rgb = np.empty((h, w, 3), np.uint8)
    rgb[:] = GROUND_RGB["terrain"]
    sem = np.full((h, w), S.TERRAIN, np.uint8)
    px = np.round((ground.xyz[:, :2] - lo) * s * 16).astype(np.int32)
    for j in range(len(ground)):
        p = px[ground.start[j]: ground.start[j] + ground.count[j]]
        cv2.fillPoly(rgb, [p], tuple(int(c) for c in ground.rgb[j]), cv2.LINE_AA, shift=4)
        cv2.fillPoly(sem, [p], int(ground.cls[j]), cv2.LINE_8, shift=4)
    low = cv2.resize(rgb, (max(w // 4, 1), max(h // 4, 1)), interpolation=cv2.INTER_AREA)
    rgba = (cv2.cvtColor(rgb, cv2.COLOR_RGB2RGBA), cv2.cvtColor(low, cv2.COLOR_RGB2RGBA))
    return GroundTexture(rgba, sem, s, lo)


def static_faces(m: Map) -> tuple[FaceSet, FaceSet, Groups]:
    """Faces of props (buildings, parked cars, street poles, trees), traffic lights (pole, arm,
    housings, lamps) and stop signs (pole, octagon facing the approach, grey back)."""
    pk = m.props
    quads: list[FaceSet] = []
    panels: list[FaceSet] = []
    gxy, gyaw, ghalf = [pk.center], [pk.yaw], [pk.size[:, :2] / 2]
    g = np.arange(len(pk))
    idx = np.arange(len(pk))
    sel = np.flatnonzero(pk.kind == PropKind.BUILDING)
    if len(sel):
        quads.append(box_faces(pk.center[sel], pk.yaw[sel], pk.size[sel, 0], pk.size[sel, 1], 0.0,
                               pk.size[sel, 2], FACADE_RGB[_hash_pick(idx[sel], len(FACADE_RGB))],
                               S.BUILDING, g[sel]))
    sel = np.flatnonzero(pk.kind == PropKind.PARKED_CAR)
    if len(sel):
        fs = vehicle_faces(pk.center[sel], pk.yaw[sel], pk.size[sel, 0], pk.size[sel, 1],
                           pk.size[sel, 2], CAR_RGB[_hash_pick(idx[sel] + 7, len(CAR_RGB))],
                           g[sel], np.zeros(len(sel), np.int64))
        fs = [f for f in fs if len(f)]
        quads += [f for f in fs if f.verts.shape[1] == 4]
        panels += [f for f in fs if f.verts.shape[1] == PANEL_K]
    sel = np.flatnonzero(pk.kind == PropKind.POLE)
    if len(sel):
        c, hh = pk.center[sel], pk.size[sel, 2]
        quads.append(box_faces(c, pk.yaw[sel], 0.22, 0.22, 0.0, hh, (110, 110, 112), S.POLE,
                               g[sel], 0))
        quads.append(box_faces(c, pk.yaw[sel], 0.7, 0.3, hh - 0.05, hh + 0.12, (70, 70, 72),
                               S.POLE, g[sel], 1))
    sel = np.flatnonzero(pk.kind == PropKind.TREE)
    if len(sel):
        c, hh, y = pk.center[sel], pk.size[sel, 2], pk.yaw[sel]
        quads.append(box_faces(c, y, 0.35, 0.35, 0.0, 2.4, (90, 65, 45), S.VEGETATION, g[sel], 0))
        leaf = np.array([(60, 110, 45), (50, 95, 40), (75, 120, 50)], float)[
            _hash_pick(idx[sel], 3)]
        quads.append(box_faces(c, y, 3.0, 3.0, 2.0, hh - 0.6, leaf, S.VEGETATION, g[sel], 1))
        quads.append(box_faces(c, y + np.pi / 4, 2.2, 2.2, hh - 1.4, hh + 0.4, leaf * 1.1,
                               S.VEGETATION, g[sel], 2, detail=True))
    n0 = len(pk)
    # traffic lights: pole with a low head (group n0 + 2k), arm with an overhead head (+1)
    for k, x in enumerate(m.lights):
        ga, gb = n0 + 2 * k, n0 + 2 * k + 1
        f = float(x.facing_yaw)
        fd = np.array([np.cos(f), np.sin(f)])
        pole = np.asarray(x.pole_xy, float)
        over = np.asarray(x.stop_line, float).mean(0) - fd * 0.8  # just past the line
        arm = over - pole
        arm_len = float(np.linalg.norm(arm))
        arm_yaw = float(np.arctan2(arm[1], arm[0]))
        one = np.ones(1)
        quads.append(box_faces(pole[None], np.array([f]), 0.26, 0.26, 0.0, 6.0, (85, 88, 90),
                               S.POLE, np.array([ga]), 0))
        quads.append(box_faces(((pole + over) / 2)[None], np.array([arm_yaw]), arm_len + 0.2,
                               0.16, 5.6, 5.78, (85, 88, 90), S.POLE, np.array([gb]), 0))
        for base, z0, grp in ((pole + fd * 0.3, 2.4, ga), (over, 4.4, gb)):
            quads.append(box_faces(base[None], np.array([f]), 0.34, 0.46, z0, z0 + 1.1,
                                   (28, 30, 30), S.TRAFFIC_LIGHT, np.array([grp]), 1))
            for lamp in range(3):
                c3 = np.array([[*(base + fd * 0.18), z0 + 0.85 - 0.3 * lamp]])
                panels.append(panel_faces(c3, np.array([f]), 0.13 * one, LAMP_DIM[lamp],
                                          S.TRAFFIC_LIGHT, np.array([grp]), 2, True,
                                          np.array([x.id]), np.array([lamp])))
        gxy += [pole[None], ((pole + over) / 2)[None]]
        gyaw += [np.array([f]), np.array([arm_yaw])]
        ghalf += [np.array([[0.4, 0.4]]), np.array([[arm_len / 2 + 0.2, 0.25]])]
    n1 = n0 + 2 * len(m.lights)
    for k, x in enumerate(m.stop_signs):
        grp = np.array([n1 + k])
        f = float(x.facing_yaw)
        fd = np.array([np.cos(f), np.sin(f), 0.0])
        c = np.asarray(x.sign_xy, float)
        quads.append(box_faces(c[None], np.array([f]), 0.08, 0.08, 0.0, 2.05, (150, 150, 150),
                               S.POLE, grp, 0))
        c3 = np.array([c[0], c[1], 2.3])
        panels.append(panel_faces((c3 + fd * 0.05)[None], np.array([f]), 0.42, (240, 240, 240),
                                  S.TRAFFIC_SIGN, grp, 1))
        panels.append(panel_faces((c3 + fd * 0.06)[None], np.array([f]), 0.36, (200, 20, 25),
                                  S.TRAFFIC_SIGN, grp, 2))
        panels.append(panel_faces((c3 + fd * 0.04)[None], np.array([f + np.pi]), 0.42,
                                  (130, 130, 130), S.TRAFFIC_SIGN, grp, 1))
        gxy.append(c[None])
        gyaw.append(np.array([f]))
        ghalf.append(np.array([[0.45, 0.45]]))
    groups = Groups(np.concatenate(gxy).astype(float), np.concatenate(gyaw).astype(float),
                    np.concatenate(ghalf).astype(float))
    qs = FaceSet.concat(quads) if quads else FaceSet.empty(4)
    ps = FaceSet.concat(panels) if panels else FaceSet.empty(PANEL_K)
    return qs, ps, groups.with_spheres([qs, ps])


_STATIC_CACHE: dict[int, tuple[Map, StaticGeometry]] = {}


def static_geometry(m: Map) -> StaticGeometry:
    """The static geometry of a map, built once and cached (keyed by the map object)."""
    hit = _STATIC_CACHE.get(id(m))
    if hit is not None and hit[0] is m:
        return hit[1]
    ground = ground_polygons(m)
    quads, panels, groups = static_faces(m)
    geo = StaticGeometry(ground, ground_texture(m, ground), quads, panels, groups,
                         FaceSet.concat([quads.padded(PANEL_K), panels]))
    if len(_STATIC_CACHE) >= 4:
        _STATIC_CACHE.pop(next(iter(_STATIC_CACHE)))
    _STATIC_CACHE[id(m)] = (m, geo)
    return geo


# ---- the snapshot -------------------------------------------------------------------------
@dataclass(frozen=True)
class Scene:
    """What the sensors see at one step.

    map; ego_xy (2,) m and ego_heading rad (world); actors (ActorTable, row 0 the ego, not
    drawn); light_state (n_lights,) LightState; static (StaticGeometry of the map); faces:
    every face (K = 8, quads padded) within `range_m` of the ego (static and actors, lamps
    coloured by the light states) and groups: their footprints and bounding spheres (static
    groups first, then one per actor).
    """

    map: Map
    ego_xy: np.ndarray
    ego_heading: float
    actors: ActorTable
    light_state: np.ndarray
    static: StaticGeometry
    faces: FaceSet
    groups: Groups

    @staticmethod
    def from_world(world, range_m: float = 150.0) -> Scene:
        """Snapshot a `sim.world.World` (light states read from its signals at the world's
        time, so forced lights show at once)."""
        e = world.ego
        return Scene.build(world.map, np.array([e.x, e.y], float), float(e.heading),
                           world.actors(), world.signals.state(world.t), range_m)

    @staticmethod
    def build(m: Map, ego_xy: np.ndarray, ego_heading: float, actors: ActorTable,
              light_state: np.ndarray, range_m: float = 150.0) -> Scene:
        geo = static_geometry(m)
        ego_xy = np.asarray(ego_xy, float)
        near = geo.groups.distance(ego_xy) < range_m
        p = geo.faces.take(np.flatnonzero(near[geo.faces.group]))
        if len(p) and (p.light >= 0).any():
            lit = p.light >= 0
            st = np.asarray(light_state, np.int64)[p.light[lit]] if len(light_state) else 0
            on = (3 - st) == p.lamp[lit]  # RED(3) -> lamp 0, YELLOW(2) -> 1, GREEN(1) -> 2
            rgb = p.rgb.copy()
            rgb[lit] = np.where(on[:, None], LAMP_LIT[p.lamp[lit]], LAMP_DIM[p.lamp[lit]])
            p = FaceSet(**{**{k: getattr(p, k) for k in FaceSet.__dataclass_fields__},
                           "rgb": rgb.astype(np.float32)})
        af, ag = actor_faces(actors, len(geo.groups))
        faces = FaceSet.concat([p, *(f.padded(PANEL_K) for f in af)])
        return Scene(m, ego_xy, float(ego_heading), actors, np.asarray(light_state), geo, faces,
                     Groups.concat([geo.groups, ag]))

    @functools.cached_property
    def world_to_ego(self) -> np.ndarray:
        """(4, 4) world -> ego frame, the inverse of `ego_to_world` (rigid: the transpose and
        a shift); computed once, since every camera of a frame uses it (read-only)."""
        e2w = self.ego_to_world()
        w2e = np.eye(4)
        w2e[:3, :3] = e2w[:3, :3].T
        w2e[:3, 3] = -w2e[:3, :3] @ e2w[:3, 3]
        w2e.flags.writeable = False
        return w2e

    def ego_to_world(self) -> np.ndarray:
        """(4, 4) ego frame (x forward, y right, z up) -> world frame."""
        c, s = np.cos(self.ego_heading), np.sin(self.ego_heading)
        m = np.eye(4)
        m[:2, :2] = [[c, -s], [s, c]]
        m[:2, 3] = self.ego_xy
        return m
