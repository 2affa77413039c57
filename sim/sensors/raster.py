"""The camera rasteriser: a pure function of a `Scene` and a `CameraSpec`.

`render_rig` renders several cameras of one frame (`render_camera`: one), in two stages: the
faces of all cameras first (`painted_faces`), then each camera's drawing (`_draw`). Per camera:
1. faces (boxes' quads, lamp and sign octagons): one vectorised pass for all the cameras
   (`_project_faces`: each camera's front faces of its visible groups transformed into its
   frame, then every test on the faces of all cameras together) drops faces outside the
   frustum or beyond `far_m`, clips the few that cross the near plane (z = NEAR_M,
   Sutherland-Hodgman) or leave a wide guard band, projects them; each camera orders its
   faces far to near (painter's order by each object's footprint distance, then by part
   rank); the largest ones (occluders, `_occlusion`: all cameras together) then mark what
   painting will cover completely: the faces painted before them that they hide
   (`hidden_faces`: most of a street's facades and what stands behind them) and the sky and
   ground tiles (TILE_PX blocks) under them;
2. ground: the ground is the plane z = 0, so the map's ground texture (see `sim.sensors.scene`)
   is mapped into the image by one homography (`cv2.warpPerspective`; a 1/4 resolution level for
   distant rows), exact per pixel, with no near-plane problem; sky (a vertical gradient)
   above the horizon; both on the tiles left free only (runs of free tiles, one warp or copy
   each; the texture is RGBA, which OpenCV warps faster, and each block is converted to RGB
   with the ground's light gain); the ground's depth and the sky mask depend on the spec only
   and are cached;
3. the faces not hidden are filled in painter's order with `cv2.fillConvexPoly`; depth
   (optical z, m; ground analytic, faces their mean z; sky SKY_DEPTH_M) and semantic ids come
   from the same pass (each only when asked for, depth also for fog; the wet-road sheen reads
   the ground's classes only, before the faces);
4. the weather (`sim.sensors.weather.Look`): the light is applied while drawing (ambient on
   every non-emissive colour, the sky gradient, wet-road darkening and horizon reflection, the
   ego's headlight beams at night, lamps always at full brightness), then `apply_look` runs
   once as the post pass (tint, fog by depth, rain streaks).
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from sim.sensors.camera import CameraSpec
from sim.sensors.scene import FaceSet, GroundTexture, Scene, footprint_distance
from sim.sensors.semantic import SemanticClass
from sim.sensors.weather import DEFAULT_LOOK, Look, Weather, apply_look, fog_weight, has_fog
from sim.sensors.weather import look as weather_look

NEAR_M = 0.1
SKY_DEPTH_M = 1000.0  # CARLA's depth camera far value
MIP_DEPTH_M = 25.0  # ground rows farther than this sample the 1/4 resolution texture
SHIFT = 4  # fixed-point bits for OpenCV drawing
TILE_PX = (32, 32)  # rows, columns: sky / ground blocks skipped when a face will cover them
SKY_LEVEL = -1  # the `level` of bands of sky rows (ground bands: their texture level)
GUARD = 8000.0  # px: projected vertices beyond this band around the image get clipped in 2D


@dataclass(frozen=True)
class CameraImage:
    """One camera's images: rgb (H, W, 3) uint8 RGB; depth (H, W) float32 optical-axis depth
    in metres (sky SKY_DEPTH_M); semantic (H, W) uint8 SemanticClass ids. depth / semantic
    are None when not requested."""

    rgb: np.ndarray
    depth: np.ndarray | None
    semantic: np.ndarray | None


# ---- per-spec constants -------------------------------------------------------------------
@dataclass(frozen=True)
class _SpecConst:
    K: np.ndarray
    ground_depth: np.ndarray  # (H, W) float32 optical z of the ground, SKY_DEPTH_M for sky
    ground_mask: np.ndarray  # (H, W) bool
    row_ground: int  # first row holding any ground pixel
    row_all_ground: int  # first row from which every pixel is ground
    row_mip: int  # rows [row_ground, row_mip) use the low-res texture
    haze_rows: tuple[int, int]
    haze_weights: tuple[np.ndarray, np.ndarray]  # (rows, W) float32 1 - a, a: blend to horizon
    bands: np.ndarray  # (b, 3) int64 row bands of tiles: level (SKY_LEVEL, texture level),
    # first row, end row
    col_edges: np.ndarray  # (c + 1,) int64 tile column edges px (0 .. W)
    tile_box: np.ndarray  # (5, b c) tiles' pixel boxes (u min, u max, v min, v max, 1)


CACHE_SIZE = 64  # entries per cache of per-spec / per-look constants
_SPEC_CACHE: dict[tuple[CameraSpec, float], _SpecConst] = {}
_SKY_CACHE: dict[tuple, np.ndarray] = {}


def _remember(cache: dict, key, value, size: int = CACHE_SIZE):
    """Store in a small insertion-ordered cache of `size` entries, dropping the oldest entry
    when full."""
    if len(cache) >= size:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


def _spec_const(spec: CameraSpec, far_m: float) -> _SpecConst:
    hit = _SPEC_CACHE.get((spec, far_m))
    if hit is not None:
        return hit
    W, H = spec.width, spec.height
    K = spec.intrinsics()
    c2e = spec.cam_to_ego()
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    dz = rays @ c2e[2, :3]  # ego-z component of each ray (optical z = 1)
    mask = dz < -1e-9
    with np.errstate(divide="ignore"):
        t = np.where(mask, -spec.z / np.where(mask, dz, -1.0), SKY_DEPTH_M)
    depth = np.minimum(t, SKY_DEPTH_M).astype(np.float32)
    rows_any = np.flatnonzero(mask.any(1))
    rows_all = np.flatnonzero(mask.all(1))
    r_g = int(rows_any[0]) if len(rows_any) else H
    r_a = int(rows_all[0]) if len(rows_all) else H
    near_rows = np.flatnonzero(np.where(mask, depth, 0).max(1) < MIP_DEPTH_M)
    r_mip = max(int(near_rows[near_rows >= r_g][0]) if (near_rows >= r_g).any() else H, r_g)
    haze0 = 0.5 * far_m
    far_rows = np.flatnonzero((mask & (depth > haze0)).any(1))
    h0, h1 = (int(far_rows[0]), int(far_rows[-1]) + 1) if len(far_rows) else (r_g, r_g)
    a = np.clip((depth[h0:h1] - haze0) / (far_m - haze0), 0.0, 1.0) * mask[h0:h1]
    a = (0.85 * a).astype(np.float32)
    bands = [(level, r, min(r + TILE_PX[0], r1))
             for level, r0, r1 in ((SKY_LEVEL, 0, r_g), (1, r_g, r_mip), (0, r_mip, H))
             for r in range(r0, r1, TILE_PX[0])]
    bands_a = np.array(bands, np.int64).reshape(-1, 3)
    cols = np.append(np.arange(0, W, TILE_PX[1]), W)
    tile_box = np.ones((5, len(bands), len(cols) - 1))  # pixel centres: the tile's - 0.5 px
    tile_box[0], tile_box[1] = cols[:-1] - 0.5, cols[1:] - 0.5
    tile_box[2], tile_box[3] = bands_a[:, 1:2] - 0.5, bands_a[:, 2:3] - 0.5
    sc = _SpecConst(K, depth, mask, r_g, r_a, r_mip, (h0, h1), (1.0 - a, a), bands_a, cols,
                    tile_box.reshape(5, -1))
    return _remember(_SPEC_CACHE, (spec, far_m), sc)


_BEAM_CACHE: dict[CameraSpec, np.ndarray] = {}


def _beam(spec: CameraSpec, sc: _SpecConst) -> np.ndarray:
    """Headlight intensity 0..1 on the ground rows (rows row_ground.., W) float32: a cone
    ahead of the ego (ego frame x 2.5 .. ~45 m), fading with distance and at its edges."""
    hit = _BEAM_CACHE.get(spec)
    if hit is not None:
        return hit
    W, H = spec.width, spec.height
    K, c2e = sc.K, spec.cam_to_ego()
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(sc.row_ground, H, dtype=float))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays @ c2e[:3, :3].T
    tt = sc.ground_depth[sc.row_ground:].astype(float)
    p = c2e[:3, 3] + d * tt[..., None]
    x, y = p[..., 0] - 2.5, np.abs(p[..., 1])
    half = 1.0 + 0.35 * np.maximum(x, 0.0)
    b = np.exp(-np.maximum(x, 0.0) / 20.0) * np.clip((half - y) / (0.4 * half), 0.0, 1.0)
    b = np.where((x > 0) & sc.ground_mask[sc.row_ground:], b, 0.0)
    return _remember(_BEAM_CACHE, spec, b.astype(np.float32))


_LIGHT_CACHE: dict[tuple[CameraSpec, float], np.ndarray] = {}
BIG_CACHE_SIZE = 12  # entries of caches of per-pixel arrays (night light, fog): two rigs'
# worth (an entry: 1-1.6 MB at 704x384, 6-9 MB at 1600x900)


def _night_light(spec: CameraSpec, sc: _SpecConst, gain: float) -> np.ndarray:
    """The ground's light factor at night on the ground rows (rows row_ground.., W, 3) float32:
    gain (<= 1) + (1 - gain) 0.85 beam (`_beam`), spread to the 3 channels (numpy
    broadcasting over a last axis of 3 is ~3x slower); cached per (spec, gain)."""
    hit = _LIGHT_CACHE.get((spec, gain))
    if hit is None:
        f = cv2.cvtColor(gain + (1.0 - gain) * 0.85 * _beam(spec, sc), cv2.COLOR_GRAY2RGB)
        hit = _remember(_LIGHT_CACHE, (spec, gain), f, BIG_CACHE_SIZE)
    return hit


_SHEEN_CACHE: dict[tuple[CameraSpec, float], np.ndarray] = {}
ROAD_CLASSES = (SemanticClass.ROAD, SemanticClass.ROADLINE)
_ROAD_LUT = np.isin(np.arange(256), ROAD_CLASSES).astype(np.float32)  # class id -> 1 on roads


def _sheen(spec: CameraSpec, sc: _SpecConst, far_m: float) -> np.ndarray:
    """Wet-road reflection weight 0..1 on the ground rows (rows row_ground.., W) float32: a
    Fresnel-like rise with ground distance, 0 at 4 m, 1 from far_m / 2 on."""
    hit = _SHEEN_CACHE.get((spec, far_m))
    if hit is None:
        d = sc.ground_depth[sc.row_ground:]
        a = np.clip((d - 4.0) / (0.5 * far_m - 4.0), 0.0, 1.0) * sc.ground_mask[sc.row_ground:]
        hit = _remember(_SHEEN_CACHE, (spec, far_m), np.sqrt(a).astype(np.float32))
    return hit


_FOG_CACHE: dict[tuple, np.ndarray] = {}


def _ground_fog(spec: CameraSpec, sc: _SpecConst, look: Look) -> np.ndarray:
    """The fog weights (H, W) float32 (`fog_weight`) of the ground's depth (sky SKY_DEPTH_M),
    cached per spec and fog (read-only)."""
    key = (spec, look.fog_start_m, look.fog_distance_m, look.fog_strength)
    hit = _FOG_CACHE.get(key)
    if hit is None:
        hit = fog_weight(sc.ground_depth, look)
        hit.flags.writeable = False
        _remember(_FOG_CACHE, key, hit, BIG_CACHE_SIZE)
    return hit


def _sky(spec: CameraSpec, look: Look, row_horizon: int) -> np.ndarray:
    key = (spec.width, spec.height, tuple(map(int, look.sky_top_rgb)),
           tuple(map(int, look.sky_bottom_rgb)), row_horizon)
    hit = _SKY_CACHE.get(key)
    if hit is None:
        t = np.clip(np.arange(spec.height) / max(row_horizon, 1), 0.0, 1.0)[:, None]
        col = (1 - t) * np.asarray(look.sky_top_rgb, float) + t * np.asarray(look.sky_bottom_rgb,
                                                                     float)
        hit = np.ascontiguousarray(np.broadcast_to(col[:, None, :].astype(np.uint8),
                                                   (spec.height, spec.width, 3)))
        _remember(_SKY_CACHE, key, hit)
    return hit


# ---- clipping -----------------------------------------------------------------------------
Polygon = list[list[float]]  # k vertices of D coordinates each


def _clip(poly: Polygon, dist: list[float]) -> Polygon:
    """Sutherland-Hodgman against one plane on a vertex list: keep the part of the convex
    polygon `poly` whose signed plane distances `dist` (one per vertex) are >= 0. Plain floats:
    a polygon has a handful of vertices, too few for numpy's per-call cost to pay."""
    out = []
    k = len(poly)
    for i in range(k):
        j = i + 1 if i + 1 < k else 0
        a, b = dist[i], dist[j]
        if a >= 0:
            out.append(poly[i])
        if (a >= 0) != (b >= 0):
            s = a / (a - b)
            out.append([p + (q - p) * s for p, q in zip(poly[i], poly[j], strict=True)])
    return out


def _clip_rect(poly: Polygon, lo: list[float], hi: list[float]) -> Polygon:
    """`clip_rect` on a vertex list."""
    for ax in (0, 1):
        if not poly:
            break
        poly = _clip(poly, [v[ax] - lo[ax] for v in poly])
        if poly:
            poly = _clip(poly, [hi[ax] - v[ax] for v in poly])
    return poly


def clip_polygon(poly: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman against one plane: keep the part of a convex polygon `poly` (k, D)
    whose signed plane distances `dist` (k,) are >= 0. Returns (m, D), m may be 0."""
    return np.array(_clip(poly.tolist(), dist.tolist()), float).reshape(-1, poly.shape[1])


def clip_near(poly_cam: np.ndarray, near: float = NEAR_M) -> np.ndarray:
    """Clip a convex polygon (k, 3) in the camera frame to z >= near."""
    return clip_polygon(poly_cam, poly_cam[:, 2] - near)


def clip_rect(poly_px: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Clip a convex polygon of pixels (k, D >= 2) to lo <= (u, v) <= hi."""
    out = _clip_rect(poly_px.tolist(), lo.tolist(), hi.tolist())
    return np.array(out, float).reshape(-1, poly_px.shape[1])


# ---- the rasteriser -----------------------------------------------------------------------
@functools.lru_cache(maxsize=CACHE_SIZE)
def _extrinsics(spec: CameraSpec) -> np.ndarray:
    """spec.extrinsics(), cached (read-only)."""
    e = spec.extrinsics()
    e.flags.writeable = False
    return e


def world_to_camera(scene: Scene, spec: CameraSpec) -> np.ndarray:
    """(4, 4) world -> camera optical frame for this scene's ego pose."""
    return _extrinsics(spec) @ scene.world_to_ego


def _visible_groups(sphere: np.ndarray, R: np.ndarray, t: np.ndarray, K: np.ndarray,
                    size: np.ndarray, far_m: float) -> np.ndarray:
    """(V, G) bool: per camera (R (V, 3, 3), t (V, 3) world -> camera optical frame, K
    (V, 3, 3) intrinsics, size (V, 2) W, H px), the bounding spheres (G, 4) touching its view
    frustum (near .. far_m)."""
    c = (sphere[:, :3] @ R.reshape(-1, 3).T).reshape(-1, len(R), 3) + t  # (G, V, 3)
    x, y, z = c[..., 0], c[..., 1], c[..., 2]
    r = sphere[:, 3:]
    tx, ty = (size[:, 0] / 2 + 2) / K[:, 0, 0], (size[:, 1] / 2 + 2) / K[:, 1, 1]
    out = (z + r > NEAR_M) & (z - r < far_m)
    out &= (np.abs(x) - tx * z) * (1.0 / np.hypot(1.0, tx)) < r
    out &= (np.abs(y) - ty * z) * (1.0 / np.hypot(1.0, ty)) < r
    return out.T


@dataclass(frozen=True)
class ProjectedFaces:
    """The n drawable faces of a camera: face (n,) indices into the scene's FaceSet; pts
    (n, P, 2) int32 fixed-point (SHIFT bits) pixel polygons, P >= K, padded by repeating the
    last vertex; nv (n,) int64 real vertex counts; depth (n,) optical depth m; box (4, n)
    pixel bounding boxes (rows u min, u max, v min, v max); area (n,) px^2 projected areas
    (unclipped: only a ranking)."""

    face: np.ndarray
    pts: np.ndarray
    nv: np.ndarray
    depth: np.ndarray
    box: np.ndarray
    area: np.ndarray


@dataclass(frozen=True)
class _View:
    """One camera's geometry for a frame: R (3, 3), t (3,) world -> camera optical frame;
    cam_w (3,) its centre in the world, m; K (3, 3) intrinsics; W, H px; gvis (G,) bool the
    groups whose bounding spheres touch its frustum (`_visible_groups`); ground (3, 3) the
    homography image px -> world ground plane m."""

    R: np.ndarray
    t: np.ndarray
    cam_w: np.ndarray
    K: np.ndarray
    W: int
    H: int
    gvis: np.ndarray
    ground: np.ndarray


def _views(scene: Scene, specs: tuple[CameraSpec, ...] | list[CameraSpec],
           far_m: float) -> list[_View]:
    """The cameras' `_View`s of this frame (the ground homographies inverted in one call)."""
    w2c = np.stack([world_to_camera(scene, spec) for spec in specs])
    Ks = [_spec_const(spec, far_m).K for spec in specs]
    K = np.stack(Ks)
    g = np.linalg.inv(K @ w2c[:, :3, [0, 1, 3]])
    R, t = w2c[:, :3, :3], w2c[:, :3, 3]
    gvis = _visible_groups(scene.groups.sphere, R, t, K,
                           np.array([(s.width, s.height) for s in specs], float), far_m)
    return [_View(R[j], t[j], -R[j].T @ t[j], Ks[j], s.width, s.height, gvis[j], g[j])
            for j, s in enumerate(specs)]


def _project_faces(fs: FaceSet, views: list[_View], far_m: float, min_area_px: float,
                   detail_m: float) -> list[ProjectedFaces]:
    """Per view, the faces of `fs` in its visible groups that face the camera, touch the
    frustum and are big and near enough, projected (clipped at the near plane and the guard
    band where they cross it). The views' faces are concatenated (camera after camera) so
    that every test after the per-view transform runs once for all of them, with per-face
    camera constants. Works vertex-major ((3, k, n) camera-frame x, y, z and (2, k, n)
    pixel u, v arrays), so that reductions over a face's k vertices run over one axis and
    each filter is one `take` of the last axis."""
    k = fs.verts.shape[1]
    idxs = []
    for v in views:
        i = np.flatnonzero(v.gvis[fs.group])
        idxs.append(i[fs.normal[i] @ v.cam_w > fs.offset[i]])
    lens = [len(i) for i in idxs]
    ends = np.cumsum(lens)
    idx = np.concatenate(idxs)
    cam = np.repeat(np.arange(len(views)), lens)  # (n,) view of each face
    vt = fs.verts.take(idx, 0).transpose(1, 0, 2)  # (k, n, 3)
    c = np.empty((3, k, len(idx)))  # camera frame x, y, z
    for v, s0, s1 in zip(views, (ends - lens).tolist(), ends.tolist(), strict=True):
        for j in range(3):
            np.matmul(vt[:, s0:s1], v.R[j], out=c[j, :, s0:s1])
        c[:, :, s0:s1] += v.t[:, None, None]
    x, y, z = c
    # per view constants, per face: frustum slopes, focal lengths, principal points, centres
    const = np.array([[(v.W / 2 + 2) / v.K[0, 0], (v.H / 2 + 2) / v.K[1, 1], v.K[0, 0],
                       v.K[1, 1], v.K[0, 2], v.K[1, 2], v.W / 2, v.H / 2] for v in views])
    sx, sy, fx, fy, cx, cy, hw, hh = const.T[:, cam]
    # culled when all its vertices are out beyond the same frustum plane
    zx, zy = z * sx, z * sy
    z_lo = z.min(0)
    keep = np.flatnonzero((z.max(0) >= NEAR_M) & (z_lo <= far_m) & ((x - zx).min(0) <= 0.0)
                          & ((x + zx).max(0) >= 0.0) & ((y - zy).min(0) <= 0.0)
                          & ((y + zy).max(0) >= 0.0))
    idx, cam, c, near = idx[keep], cam[keep], c.take(keep, 2), z_lo[keep] < NEAR_M
    fx, fy, cx, cy, hw, hh = fx[keep], fy[keep], cx[keep], cy[keep], hw[keep], hh[keep]
    uv = c[:2] * (np.stack([fx, fy])[:, None] / np.maximum(c[2], NEAR_M))
    uv += np.stack([cx, cy])[:, None]  # (2, k, n) px
    nv = fs.nverts[idx].astype(np.int64)
    # mean z of its real vertices (a face padded to k vertices repeats its last one)
    depth = (c[2].sum(0) - (k - nv) * c[2, -1]) / nv
    box = np.empty((4, len(idx)))  # rows u min, u max, v min, v max
    uv.min(1, out=box[0::2])
    uv.max(1, out=box[1::2])
    bad = near | (np.abs(box - np.stack([hw, hw, hh, hh])) > GUARD).any(0)
    # drop faces smaller than min_area_px (lamps: a tenth of it) unless they need clipping
    u, w = uv
    area = 0.5 * np.abs((u[:-1] * w[1:] - u[1:] * w[:-1]).sum(0) + u[-1] * w[0] - u[0] * w[-1])
    ok = bad | (area >= np.where(fs.emissive[idx], 0.1 * min_area_px, min_area_px))
    ok &= ~fs.detail[idx] | (depth < detail_m)
    ok = np.flatnonzero(ok)
    idx, cam, depth, bad, box, area, nv = (idx[ok], cam[ok], depth[ok], bad[ok],
                                           box.take(ok, 1), area[ok], nv[ok])
    fix = float(1 << SHIFT)
    clipped: dict[int, np.ndarray] = {}
    for i in np.flatnonzero(bad).tolist():
        p = c[:, : nv[i], ok[i]]
        p = _clip(p.T.tolist(), (p[2] - NEAR_M).tolist())
        if len(p) >= 3:
            depth[i] = np.mean([v[2] for v in p])
            fxi, fyi, cxi, cyi, hwi, hhi = const[cam[i], 2:].tolist()
            p = _clip_rect([[fxi * x / z + cxi, fyi * y / z + cyi] for x, y, z in p],
                           [hwi - GUARD, hhi - GUARD], [hwi + GUARD, hhi + GUARD])
        if len(p) >= 3:
            us, vs = [v[0] for v in p], [v[1] for v in p]
            box[:, i] = min(us), max(us), min(vs), max(vs)
            clipped[i] = np.array(p) * fix + 0.5
        else:
            clipped[i] = np.zeros((0, 2))
    P = max([k] + [len(q) for q in clipped.values()])
    pts = np.empty((len(idx), P, 2), np.int32)
    pts[:, :k] = (uv.take(ok, 2) * fix + 0.5).T
    pts[:, k:] = pts[:, k - 1: k]
    for i, q in clipped.items():
        nv[i] = len(q)
        if len(q):
            pts[i, : len(q)] = q
            pts[i, len(q):] = pts[i, len(q) - 1]
    dropped = [i for i, q in clipped.items() if len(q) < 3]  # (clipped away)
    ends = np.searchsorted(cam, np.arange(len(views)), "right").tolist()
    out = []
    for s0, s1 in zip([0, *ends[:-1]], ends, strict=True):
        d = slice(s0, s1)  # (views of the arrays of all cameras where none is dropped)
        if any(s0 <= i < s1 for i in dropped):
            d = s0 + np.flatnonzero(nv[s0:s1] >= 3)
        Pc = max([k, *(len(q) for i, q in clipped.items() if s0 <= i < s1)])
        out.append(ProjectedFaces(idx[d], pts[d, :Pc], nv[d], depth[d], box[:, d], area[d]))
    return out


OCCLUDERS = 16  # the largest drawn faces a camera tests every earlier face against
OCCLUDER_MIN_PX = 64.0  # px^2: smaller faces hide too little to be worth testing
OCCLUSION_MARGIN_PX = 2.0  # a hidden face stays this far inside its occluder (AA edges)


def _edge_planes(o: np.ndarray) -> np.ndarray:
    """(P, 5, m): the edges of m convex px polygons o (P, 2, m) (vertex-major, padded by
    repeating the last vertex) as inward unit normals and offsets, arranged so that a box row
    (u min, u max, v min, v max, 1) @ [p] is the signed distance px of the box corner deepest
    outside edge p (padding edges: +1e9)."""
    d = np.concatenate([o[1:], o[:1]]) - o
    ox, oy, dx, dy = o[:, 0], o[:, 1], d[:, 0], d[:, 1]  # (P, m)
    ln = np.hypot(dx, dy)
    edge = ln > 1e-6
    f = np.sign((ox * dy - oy * dx).sum(0)) / np.where(edge, ln, 1.0)  # orientation / length
    na, nb = -dy * f, dx * f  # (P, m) inward unit edge normals
    return np.stack([np.maximum(na, 0.0), np.minimum(na, 0.0), np.maximum(nb, 0.0),
                     np.minimum(nb, 0.0), np.where(edge, -(na * ox + nb * oy), 1e9)], 1)


def _occlusion(prs: list[ProjectedFaces], orders: list[np.ndarray],
               sizes: list[tuple[int, int]], tiles: list[np.ndarray],
               count: int = OCCLUDERS) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """What painting will overwrite completely, per camera j: its faces prs[j] painted in
    orders[j] (n,) on a sizes[j] = (W, H) px image over the sky and ground tiles tiles[j]
    (5, t) (`_SpecConst.tile_box`, painted first). Returns, per camera, (n,) bool the faces
    hidden and (t,) bool the tiles covered.

    The occluders of a camera are its `count` faces with the largest projected areas inside
    the image (at least OCCLUDER_MIN_PX); a face is hidden when the part of its bounding box
    inside the image (grown by 2 px) lies at least OCCLUSION_MARGIN_PX inside an occluder
    painted after it, a tile when it lies so inside any occluder. All cameras are done
    together: their faces and tiles padded to (V, 5, M) box arrays, their occluders to
    (V, count), the signed distances of (P, V, count, M) box corners to occluder edges in one
    float32 matmul (its rounding, ~1e-4 px, is far below the margin)."""
    V = len(prs)
    n = [len(pr.face) for pr in prs]
    t = [tb.shape[1] for tb in tiles]
    if not any(n):
        return [np.zeros(k, bool) for k in n], [np.zeros(k, bool) for k in t]
    F = max(*n, count)  # columns: F for faces, then the tiles
    box = np.zeros((V, 5, F + max(t)), np.float32)  # rows u min, u max, v min, v max, 1
    box[:, 4] = 1.0
    rank = np.full((V, F), -np.inf)
    pos = np.full(box[:, 0].shape, -1)  # painter's position; tiles (and padding) first
    for j, (pr, order, tb) in enumerate(zip(prs, orders, tiles, strict=True)):
        box[j, :4, : n[j]] = pr.box
        box[j, :, F: F + t[j]] = tb
        rank[j, : n[j]] = pr.area
        pos[j, order] = np.arange(n[j])
    fb = box[:, :4, :F]  # image boxes grown by 2 px
    np.maximum(fb, -2.0, out=fb)
    np.minimum(fb, np.array([[W + 2.0, W + 2.0, H + 2.0, H + 2.0] for W, H in sizes])[:, :, None],
               out=fb)
    np.minimum(rank, (fb[:, 1] - fb[:, 0]) * (fb[:, 3] - fb[:, 2]), out=rank)
    top = np.argpartition(rank, F - count, 1)[:, F - count:]  # (V, count) columns
    ok = np.take_along_axis(rank, top, 1) >= OCCLUDER_MIN_PX
    occ = np.where(ok, np.cumsum(n)[:, None] - np.array(n)[:, None] + top, 0).ravel()
    P = max(pr.pts.shape[1] for pr in prs)
    pts = np.concatenate([pr.pts if pr.pts.shape[1] == P else
                          np.pad(pr.pts, ((0, 0), (0, P - pr.pts.shape[1]), (0, 0)), "edge")
                          for pr in prs])
    P = int(np.concatenate([pr.nv for pr in prs])[occ].max())  # (the rest: repeats)
    lin = _edge_planes(pts[occ, :P].transpose(1, 2, 0) * (1.0 / (1 << SHIFT)))
    lin[:, 4, ~ok.ravel()] = -1e9  # (no occluder: inside nothing)
    lin = lin.reshape(P, 5, V, count).transpose(0, 2, 3, 1).astype(np.float32)
    inside = np.matmul(lin, box).min(0) >= OCCLUSION_MARGIN_PX  # (V, count, columns)
    inside &= pos[:, None] < np.take_along_axis(pos, top, 1)[:, :, None]
    out = inside.any(1)
    return ([out[j, : n[j]] for j in range(V)], [out[j, F: F + t[j]] for j in range(V)])


def hidden_faces(pr: ProjectedFaces, order: np.ndarray, W: int, H: int,
                 occluders: int = OCCLUDERS) -> np.ndarray:
    """(n,) bool: faces that painting would overwrite completely, so drawing them can be skipped.

    The faces `pr` (convex polygons) are painted in `order` (n,) on a W x H px image. A face
    is hidden when the part of its bounding box inside the image (grown by 2 px) lies at
    least OCCLUSION_MARGIN_PX inside one of the `occluders` largest faces painted after it.
    Exact for every output (colour, depth and semantics are painted in the same order)."""
    return _occlusion([pr], [order], [(W, H)], [np.zeros((5, 0))], occluders)[0][0]


BIG_M = 4.0  # groups with a footprint half-extent above this are "big" (buildings, trucks)


def painter_keys(groups, cam_xy: np.ndarray, visible: list[np.ndarray]) -> np.ndarray:
    """Far-to-near sort keys (V, G) m, per camera (cam_xy (V, 2) m), of the groups it sees
    (visible: V arrays of group indices; other groups' keys are +inf).

    Every group's key is the ground distance to its footprint. That orders boxes of similar
    size well but fails for a small object in front of a long facade seen obliquely (the
    facade's nearest point is nearer than the object). So for each visible small group, the
    ray from the camera to its centre is tested against every big footprint that camera
    sees: a big group the ray crosses before the centre must be drawn after it (key above the
    big one's), one the ray meets beyond the centre before it (key below). All cameras are
    done together: the (small, big) pairs of every camera in one flat (P,) list."""
    V = len(visible)
    key = np.full((V, len(groups)), np.inf)
    g = np.concatenate(visible)
    cv = np.repeat(np.arange(V), [len(v) for v in visible])  # (N,) camera of each entry
    c, s = groups.axes[:, g]
    d = cam_xy[cv] - groups.xy[g]
    dx, dy = d[:, 0], d[:, 1]
    o = np.stack([dx * c + dy * s, dy * c - dx * s])  # (2, N) cameras in footprints' frames
    half = groups.half[g]
    k = footprint_distance(o, half)
    key[cv, g] = k
    big = half.max(1) > BIG_M
    bg, sm = np.flatnonzero(big), np.flatnonzero(~big)  # entries (grouped by camera)
    # each camera's (small, big) pairs, small-major: pair p is (sm[ps[p]], bg[pb[p]])
    nb = np.bincount(cv[bg], minlength=V)
    cnt = nb[cv[sm]]  # (s,) pairs of each small entry: its camera's big entries
    first = np.cumsum(cnt) - cnt
    ps = np.repeat(np.arange(len(sm)), cnt)
    pb = np.arange(len(ps)) - np.repeat(first - (np.cumsum(nb) - nb)[cv[sm]], cnt)
    # the camera and the rays in each big footprint's frame (axis 0 along, 1 across it): per
    # big entry its axes, the slab offsets -h - o, h - o and its key +- 0.01, taken per pair
    hb, ob = half[bg].T, o[:, bg]
    c, s, lo0, hi0, lo1, hi1, kup, kdn = np.stack(
        [c[bg], s[bg], -hb[0] - ob[0], hb[0] - ob[0], -hb[1] - ob[1], hb[1] - ob[1],
         k[bg] + 0.01, k[bg] - 0.01]).take(pb, 1)
    dx, dy = (groups.xy[g[sm]] - cam_xy[cv[sm]]).T.take(ps, 1)  # rays, t = 1 at the centres
    # per slab (along, across) the ray's t interval inside it, t = (+-h - o) / d; a ray
    # parallel to a slab (1 / d infinite) gets (-inf, inf) inside it, an empty one outside
    with np.errstate(divide="ignore", invalid="ignore"):  # (0 * inf: NaN, no hit)
        ia, ic = 1.0 / (dx * c + dy * s), 1.0 / (dy * c - dx * s)
        a0, a1, c0, c1 = lo0 * ia, hi0 * ia, lo1 * ic, hi1 * ic
    tmin = np.maximum(np.minimum(a0, a1), np.minimum(c0, c1))
    tmax = np.minimum(np.maximum(a0, a1), np.maximum(c0, c1))
    hit = tmax >= np.maximum(tmin, 0.0)
    lower, upper = np.full(len(sm), -np.inf), np.full(len(sm), np.inf)
    if len(ps):  # (per small entry, over its pairs)
        seg = cnt > 0
        lower[seg] = np.maximum.reduceat(np.where(hit & (tmax <= 1.0), kup, -np.inf),
                                         first[seg])
        upper[seg] = np.minimum.reduceat(np.where(hit & (tmin >= 1.0), kdn, np.inf),
                                         first[seg])
    # big ones in front, behind
    key[cv[sm], g[sm]] = np.maximum(np.minimum(k[sm], upper), lower)
    return key


def painted_faces(scene: Scene, specs: tuple[CameraSpec, ...] | list[CameraSpec], far_m: float,
                  min_area_px: float, detail_m: float) -> list[tuple[ProjectedFaces, np.ndarray]]:
    """Per camera of `specs`, the faces it paints (see `RenderOptions` for far_m, min_area_px
    and detail_m; projected for all cameras in one `_project_faces` pass) and their painter's
    order (n,): far to near by group (`painter_keys`), then by rank inside a group."""
    return _painted(scene, _views(scene, specs, far_m), far_m, min_area_px, detail_m)


def _painted(scene: Scene, views: list[_View], far_m: float, min_area_px: float,
             detail_m: float) -> list[tuple[ProjectedFaces, np.ndarray]]:
    """`painted_faces` of the cameras' `views`."""
    fs = scene.faces
    prs = _project_faces(fs, views, far_m, min_area_px, detail_m)
    drawn = np.zeros((len(views), len(scene.groups)), bool)
    for j, pr in enumerate(prs):
        drawn[j, fs.group[pr.face]] = True
    gkey = painter_keys(scene.groups, np.array([v.cam_w[:2] for v in views]),
                        [np.flatnonzero(d) for d in drawn])
    return [(pr, np.lexsort((fs.rank[pr.face], -gk[fs.group[pr.face]])))
            for pr, gk in zip(prs, gkey, strict=True)]


# Beyond the texture the ground is terrain: its margin is terrain, replicated. (OpenCV 5.1's
# BORDER_CONSTANT path sets the first or last column of some sub-image warps to the border
# value inside the texture; BORDER_REPLICATE does not, and is a little faster.)
_WARP_LINEAR = {"flags": cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                "borderMode": cv2.BORDER_REPLICATE}
_WARP_NEAREST = {"flags": cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                 "borderMode": cv2.BORDER_REPLICATE}


def _shifted(M: np.ndarray, x0: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """M (b, 3, 3) @ the translations by (x0, y0) (b,) px each: homographies from sub-images
    whose first pixel is (x0, y0)."""
    out = M.copy()
    out[:, :, 2] += x0[:, None] * M[:, :, 0] + y0[:, None] * M[:, :, 1]
    return out


_SCRATCH = threading.local()  # per thread: {(H, W): (H, W, 4) uint8 image}


def _scratch(h: int, w: int) -> np.ndarray:
    """A (h, w, 4) uint8 scratch image for the ground's RGBA warps, kept between calls of this
    thread (a fresh one per camera costs page faults once the allocator returns it to the
    OS); a few sizes."""
    bufs = getattr(_SCRATCH, "bufs", None)
    if bufs is None:
        bufs = _SCRATCH.bufs = {}
    hit = bufs.get((h, w))
    if hit is None:
        hit = _remember(bufs, (h, w), np.empty((h, w, 4), np.uint8), 4)
    return hit


@functools.lru_cache(maxsize=CACHE_SIZE)
def _texture_px(px_per_m: float, x0: float, y0: float) -> np.ndarray:
    """(2, 3, 3) world ground m -> texture px of levels 0 and 1 (1/4 resolution) of a texture
    of px_per_m (level 0) whose pixel (0, 0) is at (x0, y0) m (cached, read-only)."""
    m = np.array([[[s, 0, -x0 * s], [0, s, -y0 * s], [0, 0, 1]] for s in (px_per_m,
                                                                       px_per_m / 4.0)])
    m.flags.writeable = False
    return m


def _background(tex: GroundTexture, sc: _SpecConst, g_img: np.ndarray, sky: np.ndarray,
                covered: np.ndarray, gain: float, rgb: np.ndarray,
                sem: np.ndarray | None) -> list[list[int]]:
    """Paint the sky image `sky` (H, W, 3) into the sky rows of rgb (H, W, 3) and map the
    ground texture into its ground rows, times `gain` (the ground's light), (and its classes
    into sem (H, W) when given) through g_img (3, 3) (image px -> world ground m), except on
    the tiles `covered` (b c,) bool (`_SpecConst.tile_box`) that faces will paint over: each
    band of tile rows is done as runs of free tiles, and runs repeating the band above extend
    its blocks downwards. A ground block is warped (4 channels) into a scratch image, then
    converted to RGB in place. Returns the blocks painted: [level (SKY_LEVEL, texture level),
    first row, end row, first column, end column] each."""
    nb, nc = len(sc.bands), len(sc.col_edges) - 1
    free = np.zeros((nb, nc + 2), np.int8)
    free[:, 1:-1] = ~covered.reshape(nb, nc)
    band, col = np.nonzero(np.diff(free, axis=1))  # per band: run start, end, start, ...
    runs: dict[int, list[tuple[int, int]]] = {}
    edges = sc.col_edges[col].tolist()
    for b, x0, x1 in zip(band[::2].tolist(), edges[::2], edges[1::2], strict=True):
        runs.setdefault(b, []).append((x0, x1))
    blocks: list[list[int]] = []  # level, first row, end row, first column, end column
    prev: tuple[int, list[tuple[int, int]]] | None = None
    for b, (level, r0, r1) in enumerate(sc.bands.tolist()):
        cur = (level, runs.get(b, []))
        if cur == prev:
            for blk in blocks[len(blocks) - len(cur[1]):]:
                blk[2] = r1
        else:
            blocks += [[level, r0, r1, x0, x1] for x0, x1 in cur[1]]
        prev = cur
    to_tex = _texture_px(tex.px_per_m, *tex.origin.tolist()) @ g_img  # (2, 3, 3): levels 0, 1
    at = np.array(blocks, np.int64).reshape(-1, 5)
    m_rgb = _shifted(to_tex[np.maximum(at[:, 0], 0)], at[:, 3], at[:, 1])  # (sky: unused)
    if sem is not None:
        m_sem = _shifted(to_tex[np.zeros(len(at), np.int64)], at[:, 3], at[:, 1])
    scratch = _scratch(*rgb.shape[:2])
    for i, (level, r0, r1, x0, x1) in enumerate(blocks):
        if level == SKY_LEVEL:
            rgb[r0:r1, x0:x1] = sky[r0:r1, x0:x1]
            continue
        out = rgb[r0:r1, x0:x1]
        cv2.warpPerspective(tex.rgba[level], m_rgb[i], (x1 - x0, r1 - r0),
                            dst=scratch[r0:r1, x0:x1], **_WARP_LINEAR)
        cv2.cvtColor(scratch[r0:r1, x0:x1], cv2.COLOR_RGBA2RGB, dst=out)
        if gain != 1.0:
            cv2.convertScaleAbs(out, dst=out, alpha=gain)
        if sem is not None:
            cv2.warpPerspective(tex.semantic, m_sem[i], (x1 - x0, r1 - r0),
                                dst=sem[r0:r1, x0:x1], **_WARP_NEAREST)
    return blocks


def _haze(sc: _SpecConst, sky: np.ndarray, blocks: list[list[int]], rgb: np.ndarray) -> None:
    """Blend the ground of rgb (H, W, 3) into the horizon colour of the sky image `sky`
    (H, W, 3) by `_SpecConst.haze_weights`, on the ground blocks painted (`_background`) only:
    the tiles left out are painted over by faces."""
    h0, h1 = sc.haze_rows
    w0, w1 = sc.haze_weights
    for level, r0, r1, x0, x1 in blocks:
        a, b = max(r0, h0), min(r1, h1)
        if a < b and level != SKY_LEVEL:
            out = rgb[a:b, x0:x1]
            cv2.blendLinear(out, sky[a:b, x0:x1], w0[a - h0: b - h0, x0:x1],
                            w1[a - h0: b - h0, x0:x1], dst=out)


def _polygons(pr: ProjectedFaces, order: np.ndarray) -> list[np.ndarray]:
    """The polygons (nv, 2) int32 of the faces `order` (n,) of pr, in that order: views of
    pr.pts, most of them quads (taken in one go)."""
    pts, nv = pr.pts[order], pr.nv[order]
    polys = list(pts[:, :4])
    for i in np.flatnonzero(nv != 4).tolist():
        polys[i] = pts[i, : nv[i]]
    return polys


@dataclass(frozen=True)
class RenderOptions:
    """What the rasteriser draws (`render_camera` / `render_rig` keyword arguments).

    depth / semantic: also give the depth / semantic image; far_m: faces wholly beyond this
    optical depth (m) are dropped and the ground hazes into the horizon colour towards it;
    antialias: anti-aliased face edges (slower); min_area_px: faces projecting smaller than
    this (px^2) are skipped (lamps: a tenth of it); detail_m: detail faces (chassis, vehicle
    lamps, tree tops) farther than this (m) are skipped (not at night)."""

    depth: bool = True
    semantic: bool = True
    far_m: float = 120.0
    antialias: bool = True
    min_area_px: float = 1.5
    detail_m: float = 35.0


def render_camera(scene: Scene, spec: CameraSpec, look: Look | None = None, *,
                  rng: np.random.Generator | None = None, **options) -> CameraImage:
    """Render one camera. Returns a `CameraImage` (rgb always; depth / semantic if asked).

    look: the weather's `Look` (default: `DEFAULT_LOOK`, clear noon), applied in full: the light
    while drawing, then `apply_look` (tint, fog, rain streaks drawn from `rng`) once;
    options: `RenderOptions` fields (depth, semantic, far_m, antialias, min_area_px, detail_m).
    """
    return _render(scene, [spec], look or DEFAULT_LOOK, rng, RenderOptions(**options))[0]


def _render(scene: Scene, specs: tuple[CameraSpec, ...] | list[CameraSpec], look: Look,
            rng: np.random.Generator | None, opts: RenderOptions) -> list[CameraImage]:
    """Render the cameras `specs` (see `render_camera`): the faces of all of them first
    (`painted_faces`, one geometry pass), then each camera's drawing (`_draw`), in order."""
    far_m = opts.far_m
    views = _views(scene, specs, far_m)
    painted = _painted(scene, views, far_m, opts.min_area_px,
                       math.inf if look.night else opts.detail_m)
    prs, orders = [p[0] for p in painted], [p[1] for p in painted]
    hidden, covered = _occlusion(prs, orders, [(s.width, s.height) for s in specs],
                                 [_spec_const(s, far_m).tile_box for s in specs])
    return [_draw(scene, spec, v, look, pr, order[~hid[order]], cov, rng, opts)
            for spec, v, pr, order, hid, cov in zip(specs, views, prs, orders, hidden, covered,
                                                    strict=True)]


def _draw(scene: Scene, spec: CameraSpec, view: _View, look: Look, pr: ProjectedFaces,
          order: np.ndarray, covered: np.ndarray, rng: np.random.Generator | None,
          opts: RenderOptions) -> CameraImage:
    """Draw one camera's image (its `view` of this frame) from its painted faces `pr` in
    painter's `order` (m,) (`painted_faces`, less the faces hidden by later ones): sky and
    ground except on the tiles `covered` (b c,) bool (`_occlusion`), the faces, the
    weather's post pass (see `render_camera` and `RenderOptions` for the arguments)."""
    W, H = spec.width, spec.height
    depth, semantic, far_m = opts.depth, opts.semantic, opts.far_m
    sc = _spec_const(spec, far_m)
    fog = has_fog(look)
    sheen = look.road_specular > 0

    # ---- sky and ground
    sky = _sky(spec, look, sc.row_ground)
    rgb = np.empty((H, W, 3), np.uint8)
    sem = None
    if semantic or sheen:  # the wet-road sheen needs the ground's classes
        sem = np.empty((H, W), np.uint8)
        sem[: sc.row_ground] = SemanticClass.SKY
    gain = look.ambient * (1.0 - look.road_darkening)
    blocks = _background(scene.static.texture, sc, view.ground, sky, covered,
                         1.0 if look.night else gain, rgb, sem)
    g = rgb[sc.row_ground:]
    # Per-pixel weights (rows, W) are spread to the 3 channels (cvtColor) before they multiply
    # the (rows, W, 3) float image: numpy broadcasting over a last axis of 3 is ~3x slower.
    # The image is made float32 by numpy first: OpenCV's uint8 -> float32 arithmetic
    # (dtype=CV_32F) is several times slower than the conversion plus float32 arithmetic.
    if look.night:  # the ego's headlight beams on the ground: gain <= 1, so the light
        # factor gain + (1 - gain) 0.85 beam stays below 1 and the product within 0..255
        lit = g.astype(np.float32)
        cv2.multiply(lit, _night_light(spec, sc, gain), dst=lit)
        np.copyto(g, lit, casting="unsafe")
    if sheen:  # the wet road mirrors the horizon sky, more at grazing angles:
        # lit + a (sky - lit), computed as lit - a (lit - sky) (the same float32 result)
        a = _sheen(spec, sc, far_m) * np.float32(0.6 * look.road_specular)
        a *= cv2.LUT(sem[sc.row_ground:], _ROAD_LUT)
        sky_rgb = (*np.asarray(look.sky_bottom_rgb, np.float32).tolist(), 0.0)
        lit = g.astype(np.float32)
        d = cv2.subtract(lit, sky_rgb)
        cv2.multiply(d, cv2.cvtColor(a, cv2.COLOR_GRAY2RGB), dst=d)
        cv2.subtract(lit, d, dst=lit)
        np.copyto(g, lit, casting="unsafe")
    _haze(sc, sky, blocks, rgb)
    if sc.row_all_ground > sc.row_ground:  # rows holding both sky and ground
        r0, r1 = sc.row_ground, sc.row_all_ground
        skyp = ~sc.ground_mask[r0:r1]
        np.copyto(rgb[r0:r1], sky[r0:r1], where=skyp[..., None])
        if sem is not None:
            sem[r0:r1][skyp] = SemanticClass.SKY
    dep = sc.ground_depth.copy() if depth else None
    # without a depth image, fog weights are painted in its place (a weight per face)
    fog_w = _ground_fog(spec, sc, look).copy() if fog and not depth else None

    # ---- painting
    if len(order):
        fs = scene.faces
        polys = _polygons(pr, order)
        face = pr.face[order]
        cols = fs.rgb[face]
        if look.ambient != 1.0:
            cols = cols * np.where(fs.emissive[face], 1.0, look.ambient)[:, None]
        line = cv2.LINE_AA if opts.antialias else cv2.LINE_8
        fill = cv2.fillConvexPoly
        for q, col in zip(polys, cols.astype(np.int64).tolist(), strict=True):
            fill(rgb, q, col, line, SHIFT)
        if dep is not None:
            for q, d in zip(polys, pr.depth[order].tolist(), strict=True):
                fill(dep, q, d, cv2.LINE_8, SHIFT)
        if fog_w is not None:  # (a depth image holds float32 depths)
            fw = fog_weight(pr.depth[order].astype(np.float32), look)
            for q, v in zip(polys, fw.tolist(), strict=True):
                fill(fog_w, q, v, cv2.LINE_8, SHIFT)
        if semantic:  # (the sheen only reads the ground's classes, before the faces)
            for q, cl in zip(polys, fs.cls[face].tolist(), strict=True):
                fill(sem, q, cl, cv2.LINE_8, SHIFT)
    rgb = apply_look(rgb, dep if fog else None, look, rng, fog_w=fog_w)
    return CameraImage(rgb, dep if depth else None, sem if semantic else None)


def render_rig(scene: Scene, specs: tuple[CameraSpec, ...] | list[CameraSpec],
               weather: Weather | None = None, rng: np.random.Generator | None = None,
               **options) -> dict[str, CameraImage]:
    """Render several cameras under one weather (default ClearNoon): {spec.id: CameraImage},
    the images `render_camera` gives, with the faces of all cameras projected in one pass.
    Rain streaks are drawn from `rng` camera after camera (default: seed 0); `options` are
    `RenderOptions` fields (depth, semantic, far_m, antialias, min_area_px, detail_m)."""
    lk = DEFAULT_LOOK if weather is None else weather_look(weather)
    if rng is None and lk.rain_streaks_per_mpx > 0:
        rng = np.random.default_rng(0)
    images = _render(scene, specs, lk, rng, RenderOptions(**options))
    return {s.id: im for s, im in zip(specs, images, strict=True)}
