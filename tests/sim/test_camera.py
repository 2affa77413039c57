"""Tests for the camera rig and rasteriser (sim.sensors.camera / scene / raster)."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from sim.actors import ActorTable
from sim.sensors import raster
from sim.sensors.camera import DEFAULT_RIG, CameraSpec, rig
from sim.sensors.raster import (
    SHIFT,
    SKY_DEPTH_M,
    ProjectedFaces,
    clip_near,
    clip_rect,
    hidden_faces,
    painted_faces,
    render_camera,
    render_rig,
    world_to_camera,
)
from sim.sensors.scene import GROUND_RGB, Scene
from sim.sensors.semantic import SemanticClass, colorize
from sim.sensors.weather import DEFAULT_LOOK, look, weather_from_name
from sim.types import ActorKind, Controller, LightState
from tests.sim.helpers import quiet_world

FRONT = CameraSpec("CAM_FRONT", 0.8, 0.0, 1.6, fov=70.0, width=352, height=192)


@pytest.fixture(scope="module")
def world():
    return quiet_world("urban", 0)


def _table(world, boxes: list[tuple[float, float, float, float, float, float]]) -> ActorTable:
    """The ego plus static boxes given as (ego-frame x, y m, length, width, height m, id)."""
    ego = world.ego_table()
    if not boxes:
        return ego
    e = world.ego
    c, s = np.cos(e.heading), np.sin(e.heading)
    b = np.array(boxes, float)
    xy = e.xy + b[:, :1] * np.array([c, s]) + b[:, 1:2] * np.array([-s, c])
    n = len(b)
    other = ActorTable(
        id=b[:, 5].astype(np.int64), kind=np.full(n, int(ActorKind.VEHICLE)),
        controller=np.full(n, int(Controller.SCRIPT)), xy=xy, heading=np.full(n, e.heading),
        speed=np.zeros(n), length=b[:, 2], width=b[:, 3], height=b[:, 4],
        lane=np.full(n, -1), s=np.zeros(n), role=np.zeros(n, np.int64))
    return ActorTable.concat([ego, other])


def _scene(world, boxes=()) -> Scene:
    e = world.ego
    return Scene.build(world.map, e.xy, e.heading, _table(world, list(boxes)),
                       world.signals.state(world.t))


def test_rig_matches_reference() -> None:
    ids = [s.id for s in DEFAULT_RIG]
    assert ids == ["CAM_FRONT", "CAM_FRONT_LEFT", "CAM_FRONT_RIGHT", "CAM_BACK_LEFT", "CAM_BACK",
                   "CAM_BACK_RIGHT"]
    back = DEFAULT_RIG[4]
    assert (back.x, back.yaw, back.fov, back.width, back.height) == (-2.0, 180.0, 110.0, 704, 384)
    assert all(s.width == 1600 and s.height == 900 for s in rig(1600, 900))
    for s in DEFAULT_RIG:  # extrinsics and cam_to_ego are inverses
        np.testing.assert_allclose(s.extrinsics() @ s.cam_to_ego(), np.eye(4), atol=1e-12)


def test_known_point_projects_to_hand_computed_pixel() -> None:
    spec = CameraSpec("c", 0.8, 0.0, 1.6, fov=90.0, width=200, height=100)  # f = 100 px
    K = spec.intrinsics()
    np.testing.assert_allclose(K, [[100, 0, 100], [0, 100, 50], [0, 0, 1]], atol=1e-9)
    # 10 m ahead of the camera, 2 m to the right, 1 m below it
    uv, z = spec.project_ego(np.array([[10.8, 2.0, 0.6]]))
    np.testing.assert_allclose(uv[0], [120.0, 60.0], atol=1e-9)
    assert z[0] == pytest.approx(10.0)
    # a camera turned right by 90 degrees sees that right-hand point straight ahead
    right = CameraSpec("r", 0.0, 0.0, 1.6, yaw=90.0, fov=90.0, width=200, height=100)
    uv, z = right.project_ego(np.array([[0.0, 5.0, 1.6]]))
    np.testing.assert_allclose(uv[0], [100.0, 50.0], atol=1e-9)
    assert z[0] == pytest.approx(5.0)
    # world -> pixel through a scene whose ego faces +y (heading 90 degrees)
    w = quiet_world("urban", 0)
    w.reset(0, np.array([-100.0, -100.0]), np.pi / 2)
    sc = _scene(w)
    m = world_to_camera(sc, spec)
    # right of travel is lateral(pi / 2) = (-1, 0): world -x
    p = m @ np.array([-100.0 - 2.0, -100.0 + 10.8, 0.6, 1.0])
    uvw = K @ p[:3]
    np.testing.assert_allclose(uvw[:2] / uvw[2], [120.0, 60.0], atol=1e-9)


@pytest.mark.parametrize("field, value", [("fov", 0.0), ("fov", -10.0), ("fov", 180.0),
                                          ("width", 0), ("height", 0), ("height", -5)])
def test_bad_specs_raise_naming_the_field(field: str, value) -> None:
    kw = dict(id="CAM_X", x=0.0, y=0.0, z=1.6, fov=70.0, width=64, height=32)
    kw[field] = value
    with pytest.raises(ValueError, match=rf"CAM_X.*{field} = {value}"):
        CameraSpec(**kw)


def test_things_behind_the_camera_do_not_appear(world) -> None:
    base = render_camera(_scene(world), FRONT).rgb
    behind = render_camera(_scene(world, [(-8.0, 0.0, 4.5, 2.0, 1.5, 11)]), FRONT).rgb
    assert np.array_equal(base, behind)
    ahead = render_camera(_scene(world, [(12.0, 0.0, 4.5, 2.0, 1.5, 11)]), FRONT).rgb
    assert not np.array_equal(base, ahead)


def test_nearer_box_hides_farther_one(world) -> None:
    near = (10.0, 0.0, 3.0, 3.0, 3.0, 21)
    far = (25.0, 0.0, 6.0, 6.0, 6.0, 22)
    v = FRONT.height // 2 + 8  # just below the horizon: both boxes cover it
    u = FRONT.width // 2
    only_near = render_camera(_scene(world, [near]), FRONT)
    only_far = render_camera(_scene(world, [far]), FRONT)
    both = render_camera(_scene(world, [far, near]), FRONT)
    both_rev = render_camera(_scene(world, [near, far]), FRONT)
    assert not np.array_equal(only_near.rgb[v, u], only_far.rgb[v, u])
    for img in (both, both_rev):
        assert np.array_equal(img.rgb[v, u], only_near.rgb[v, u])
        assert img.semantic[v, u] == SemanticClass.VEHICLE
        assert 7.5 < img.depth[v, u] < 8.0  # the near box's front face, 7.7 m from the camera


def test_near_plane_crossing_box_is_clipped_not_smeared(world) -> None:
    """A long wall right of the ego, from behind the camera to far ahead: drawn on the right
    half of the image only, reaching the image border (clipped at z = 0.1 m)."""
    wall = (0.0, 3.5, 40.0, 1.0, 4.0, 31)
    img = render_camera(_scene(world, [wall]), FRONT)
    veh = np.isin(img.semantic, [SemanticClass.VEHICLE, SemanticClass.TRUCK])  # 40 m: a truck
    assert veh[:, : FRONT.width // 2 - 4].sum() == 0
    assert veh[:, -1].sum() > FRONT.height // 3  # touches the right border over a long run
    assert np.isfinite(img.depth).all() and (img.depth > 0).all()


def test_ground_depth_sky_and_road_under_the_ego() -> None:
    w = quiet_world("urban", 0)
    lt = w.map.lanes
    lane = int(np.flatnonzero((lt.junction < 0) & (lt.length > 60) & (lt.kind == 0))[0])
    xy, h = lt.pose(np.array([lane]), np.array([30.0]))
    w.reset(0, xy[0], float(h[0]))
    img = render_camera(_scene(w), FRONT)
    Hh, W = FRONT.height, FRONT.width
    # analytic ground depth at the bottom centre pixel: z = height * f / (v - cy)
    f = FRONT.intrinsics()[0, 0]
    assert img.depth[Hh - 1, W // 2] == pytest.approx(1.6 * f / (Hh - 1 - Hh / 2), rel=1e-4)
    top = img.semantic[0, W // 3: 2 * W // 3]  # the sky over the street (buildings beside)
    assert (top == SemanticClass.SKY).mean() > 0.5
    assert (img.depth[0, W // 3: 2 * W // 3][top == SemanticClass.SKY] == SKY_DEPTH_M).all()
    bottom = img.semantic[-3:, W // 4: 3 * W // 4]  # the lane under the ego (markings allowed)
    assert np.isin(bottom, [SemanticClass.ROAD, SemanticClass.ROADLINE]).all()
    assert (bottom == SemanticClass.ROAD).mean() > 0.5
    assert colorize(img.semantic).shape == (Hh, W, 3)


def _light_scene(state: LightState):
    w = quiet_world("urban", 0)
    light = w.map.lights[0]
    lt = w.map.lanes
    xy, h = lt.pose(np.array([light.lane_id]), np.array([light.stop_s - 15.0]))
    w.reset(0, xy[0], float(h[0]))
    w.signals.force([light.id], state)
    return w, light, Scene.from_world(w)


@pytest.mark.parametrize("state", [LightState.RED, LightState.GREEN])
def test_light_ahead_shows_its_lamp_colour(state: LightState) -> None:
    _w, light, sc = _light_scene(state)
    spec = CameraSpec("CAM_FRONT", 0.8, 0.0, 1.6, fov=70.0, width=704, height=384)
    img = render_camera(sc, spec)
    fd = np.array([np.cos(light.facing_yaw), np.sin(light.facing_yaw)])
    over = light.stop_line.mean(0) - fd * 0.8 + fd * 0.19
    lamp_z = {LightState.RED: 4.4 + 0.85, LightState.GREEN: 4.4 + 0.85 - 0.6}[state]
    p = world_to_camera(sc, spec) @ np.array([over[0], over[1], lamp_z, 1.0])
    uvw = spec.intrinsics() @ p[:3]
    u, v = (uvw[:2] / uvw[2]).round().astype(int)
    assert 0 <= u < spec.width and 0 <= v < spec.height
    patch = img.rgb[v - 1: v + 2, u - 1: u + 2].reshape(-1, 3).astype(int)
    r, g, b = patch.mean(0)
    if state == LightState.RED:
        assert r > 200 and g < 90 and b < 90, (r, g, b)
    else:
        assert g > 200 and r < 90, (r, g, b)
    assert (img.semantic[v - 1: v + 2, u - 1: u + 2] == SemanticClass.TRAFFIC_LIGHT).all()


def test_clip_near_keeps_the_front_part() -> None:
    quad = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 3.0], [0.0, 0.0, 3.0]])
    out = clip_near(quad, 0.1)
    assert len(out) == 4 and (out[:, 2] >= 0.1 - 1e-12).all()
    assert out[:, 2].min() == pytest.approx(0.1)
    assert len(clip_near(quad - [0, 0, 10.0], 0.1)) == 0


def test_look_night_and_fog(world) -> None:
    """One Look drives everything: ClearNight is dark (the rasteriser's ambient) with the sky
    in its own colours and lamps lit; fog from the post pass fades far pixels to its colour."""
    sc = _scene(world, [(12.0, 0.0, 4.5, 2.0, 1.5, 41)])
    day = render_camera(sc, FRONT)
    night_look = look(weather_from_name("ClearNight"))
    night = render_camera(sc, FRONT, night_look)
    g = slice(FRONT.height // 2 + 5, None)
    assert night.rgb[g].mean() < 0.6 * day.rgb[g].mean()
    assert night.rgb.mean() < 0.5 * day.rgb.mean()
    plain = replace(night_look, fog_strength=0.0, sun_tint_rgb=(1.0, 1.0, 1.0))
    top = render_camera(sc, FRONT, plain).rgb[0, 0].tolist()
    assert np.abs(np.array(top) - night_look.sky_top_rgb).max() <= 1  # the sky's own colours
    foggy = replace(DEFAULT_LOOK, fog_distance_m=20.0, fog_start_m=0.0, fog_strength=1.0)
    fog = render_camera(sc, FRONT, foggy)
    far = day.depth > 60.0
    assert np.abs(fog.rgb[far].astype(int) - np.asarray(foggy.fog_rgb)).mean() < 10


def test_wet_road_darker_and_rain_streaks(world) -> None:
    """HardRainNoon: the wet ground in front is darker than at ClearNoon, and rain streaks differ
    between rng seeds while a seed replays exactly."""
    sc = _scene(world, [])
    spec = CameraSpec("CAM_FRONT", 0.8, 0.0, 1.6, fov=70.0, width=352, height=192)
    dry = render_camera(sc, spec)
    rain = weather_from_name("HardRainNoon")
    wet = render_rig(sc, [spec], rain, np.random.default_rng(3))["CAM_FRONT"]
    again = render_rig(sc, [spec], rain, np.random.default_rng(3))["CAM_FRONT"]
    other = render_rig(sc, [spec], rain, np.random.default_rng(4))["CAM_FRONT"]
    near = (dry.semantic != SemanticClass.SKY) & (dry.depth < 15.0)
    assert near.sum() > 500
    assert wet.rgb[near].mean() < 0.8 * dry.rgb[near].mean()
    assert np.array_equal(wet.rgb, again.rgb) and not np.array_equal(wet.rgb, other.rgb)


def test_small_object_in_front_of_a_long_facade_stays_visible(world) -> None:
    """A box on the camera side of a long wall seen obliquely: the wall's nearest point is
    closer than the box, yet the box is in front of it along every ray that meets both."""
    spec = CameraSpec("CAM_FRONT", 0.8, 0.0, 1.6, fov=90.0, width=352, height=192)
    wall = (25.0, 7.0, 40.0, 2.0, 6.0, 51)  # x 5..45 m, inner face 6 m right of the ego
    box = (12.0, 3.0, 1.0, 1.0, 2.5, 52)  # ray through it meets the wall at x ~ 24 m
    only_box = render_camera(_scene(world, [box]), spec)
    both = render_camera(_scene(world, [wall, box]), spec)
    uv, _ = spec.project_ego(np.array([[11.5, 3.0, 1.2]]))  # its rear face centre
    u, v = uv[0].round().astype(int)
    assert np.array_equal(both.rgb[v, u], only_box.rgb[v, u])
    # and behind the wall the box disappears
    hidden = (30.0, 12.0, 1.0, 1.0, 2.5, 53)
    uv, _ = spec.project_ego(np.array([[29.5, 12.0, 1.2]]))
    u, v = uv[0].round().astype(int)
    w_only = render_camera(_scene(world, [wall]), spec)
    assert np.array_equal(render_camera(_scene(world, [wall, hidden]), spec).rgb[v, u],
                          w_only.rgb[v, u])


def test_back_camera_sees_behind_and_rendering_is_pure(world) -> None:
    sc = _scene(world, [(-12.0, 0.0, 4.5, 2.0, 1.5, 61)])
    back = DEFAULT_RIG[4]
    a = render_camera(sc, back)
    b = render_camera(sc, back)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.semantic, b.semantic)
    uv, z = back.project_ego(np.array([[-9.75, 0.0, 0.8]]))  # the box's front face centre
    u, v = uv[0].round().astype(int)
    assert z[0] == pytest.approx(7.75)
    assert a.semantic[v, u] == SemanticClass.VEHICLE
    assert a.depth[v, u] == pytest.approx(7.75, abs=0.3)


def _projected(polys: list[list[tuple[float, float]]]) -> ProjectedFaces:
    """Faces given as pixel quads (u, v) for `hidden_faces` (only pts, box and area matter)."""
    px = np.array(polys, float)
    u, v = px[..., 0], px[..., 1]
    area = 0.5 * np.abs((u * np.roll(v, -1, 1) - np.roll(u, -1, 1) * v).sum(1))
    n = len(px)
    return ProjectedFaces(np.arange(n), (px * (1 << SHIFT) + 0.5).astype(np.int32),
                          np.full(n, 4), np.ones(n),
                          np.array([u.min(1), u.max(1), v.min(1), v.max(1)]), area)


def test_hidden_faces_need_a_later_face_covering_them() -> None:
    big = [(10, 10), (300, 10), (300, 180), (10, 180)]
    inside = [(50, 50), (80, 50), (80, 80), (50, 80)]
    across = [(290, 50), (320, 50), (320, 80), (290, 80)]  # crosses the big face's edge
    off = [(200, 150), (400, 150), (400, 178), (200, 178)]  # inside where it is in the image
    pr = _projected([inside, across, off, big, inside])
    hidden = hidden_faces(pr, np.arange(5), 352, 192)
    assert hidden.tolist() == [True, False, False, False, False]  # the last one: painted after
    big_w = [(10, 10), (360, 10), (360, 180), (10, 180)]  # beyond the right border
    assert hidden_faces(_projected([off, big_w]), np.arange(2), 352, 192).tolist() == [
        True, False]


def test_hidden_faces_leave_no_visible_pixel(world) -> None:
    """On a map scene with a wall ahead and a car behind it, every face the cull skips is
    overdrawn completely (an id buffer painted in the same order keeps none of its pixels),
    and the cull skips the car."""
    scene = _scene(world, [(8.0, 0.0, 1.0, 30.0, 6.0, 71), (20.0, 0.0, 4.5, 2.0, 1.5, 72)])
    skipped = 0
    for spec in rig(352, 192):
        [(pr, order)] = painted_faces(scene, [spec], 120.0, 1.5, 35.0)
        ids = np.full((spec.height, spec.width), -1, np.int32)
        for i in order.tolist():
            cv2.fillConvexPoly(ids, pr.pts[i, : pr.nv[i]], i, cv2.LINE_8, SHIFT)
        hidden = hidden_faces(pr, order, spec.width, spec.height)
        assert not np.isin(ids, np.flatnonzero(hidden)).any()
        car = scene.faces.group[pr.face] == len(scene.groups) - 1
        skipped += int((hidden & car).sum())
    assert skipped > 0


def test_face_depth_is_the_mean_of_its_own_vertices(world) -> None:
    """A face's depth (what the depth image and fog use) is the mean optical z of its real
    vertices: quads are padded to K = 8 vertices by repeating the last one, which must not
    weigh in (an oblique wall's faces span metres of depth)."""
    scene = _scene(world, [(14.0, 6.0, 20.0, 1.0, 4.0, 71)])
    [(pr, _)] = painted_faces(scene, [FRONT], 120.0, 1.5, 35.0)
    w2c = world_to_camera(scene, FRONT)
    fs = scene.faces
    wall = fs.group[pr.face] == len(scene.groups) - 1
    assert wall.sum() >= 2
    for i in np.flatnonzero(wall):
        v = fs.verts[pr.face[i], : fs.nverts[pr.face[i]]]
        z = v @ w2c[2, :3] + w2c[2, 3]
        assert (z > 0.1).all()  # (not clipped)
        assert pr.depth[i] == pytest.approx(z.mean(), abs=1e-9)
    assert np.ptp(pr.depth[wall]) > 1.0


def test_painter_keys_of_a_camera_do_not_depend_on_the_others(world) -> None:
    """painter_keys does all cameras together (their (small, big) group pairs padded to one
    array): each camera's keys equal its keys computed alone; a small car in front of a long
    wall seen obliquely (the wall's nearest point nearer than the car) is drawn after it."""
    scene = _scene(world, [(10.0, 7.0, 30.0, 1.0, 6.0, 71), (15.0, 5.0, 4.5, 2.0, 1.5, 72)])
    rng = np.random.default_rng(3)
    e = np.asarray(world.ego.xy, float)
    cams = e + rng.normal(0.0, 2.0, (5, 2))
    near = np.flatnonzero(scene.groups.distance(e) < 60.0)
    visible = [np.sort(rng.choice(near, size=len(near) // (j + 1), replace=False))
               for j in range(5)]
    car, wall = len(scene.groups) - 1, len(scene.groups) - 2
    visible[0] = np.union1d(visible[0], [car, wall])
    keys = raster.painter_keys(scene.groups, cams, visible)
    assert keys.shape == (5, len(scene.groups))
    for j in range(5):
        alone = raster.painter_keys(scene.groups, cams[j:j + 1], visible[j:j + 1])[0]
        assert np.array_equal(keys[j], alone)
        assert np.isinf(np.delete(keys[j], visible[j])).all()
    pair = np.array([car, wall])
    ego = raster.painter_keys(scene.groups, e[None], [pair])[0]
    far = scene.groups.distance(e, pair)
    assert far[0] > far[1] and ego[car] < ego[wall]


def test_tiles_under_the_largest_faces_are_skipped_exactly(world, monkeypatch) -> None:
    """The sky and ground tiles that an occluder covers are left blank, and painting covers
    them: the images equal those of a render that paints every tile (semantics up to
    nearest-texel ties at block edges), and some tiles were skipped."""
    scene = _scene(world, [(8.0, 0.0, 1.0, 30.0, 6.0, 71), (5.0, -4.0, 4.5, 2.0, 1.5, 72)])
    background = raster._background
    skipped: list[int] = []

    def counted(tex, sc, g_img, sky, covered, gain, rgb, sem):
        skipped.append(int(covered.sum()))
        return background(tex, sc, g_img, sky, covered, gain, rgb, sem)

    def every_tile(tex, sc, g_img, sky, covered, gain, rgb, sem):
        return background(tex, sc, g_img, sky, np.zeros_like(covered), gain, rgb, sem)

    for spec in rig(352, 192):
        monkeypatch.setattr(raster, "_background", counted)
        a = render_camera(scene, spec)
        monkeypatch.setattr(raster, "_background", every_tile)
        b = render_camera(scene, spec)
        assert np.array_equal(a.depth, b.depth)
        d = np.abs(a.rgb.astype(int) - b.rgb)
        assert d.max() <= 1 and (d > 0).mean() < 1e-3
        assert (a.semantic != b.semantic).mean() < 1e-3
    assert max(skipped) > 0


def test_ground_texture_border_is_terrain(world) -> None:
    """The cameras warp the ground with BORDER_REPLICATE, which is right while every level's
    outermost texels are terrain (the texture's margin)."""
    tex = Scene.build(world.map, world.ego.xy, world.ego.heading, world.ego_table(),
                      world.signals.state(world.t)).static.texture
    for img, v in [(lvl, np.array([*GROUND_RGB["terrain"], 255])) for lvl in tex.rgba] + [
            (tex.semantic, np.array(SemanticClass.TERRAIN))]:
        border = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])
        assert (border == v).all()


def test_clip_rect_keeps_the_part_inside() -> None:
    """A square half outside the image's left and top edges keeps its inside quarter; one
    wholly outside vanishes."""
    sq = np.array([[-5.0, -5.0], [5.0, -5.0], [5.0, 5.0], [-5.0, 5.0]])
    out = clip_rect(sq, np.array([0.0, 0.0]), np.array([100.0, 100.0]))
    assert out.shape == (4, 2) and out.min() == 0.0 and out.max() == 5.0
    nxt = np.roll(out, -1, 0)
    area = 0.5 * abs((out[:, 0] * nxt[:, 1] - out[:, 1] * nxt[:, 0]).sum())
    assert area == 25.0
    assert len(clip_rect(sq - 50.0, np.array([0.0, 0.0]), np.array([100.0, 100.0]))) == 0


def test_footprint_distance_matches_brute_force() -> None:
    """Groups.distance (through the footprints' frames, Groups.local) equals the distance to
    densely sampled footprint rectangles, 0 inside, with or without a selection."""
    from sim.sensors.scene import Groups

    rng = np.random.default_rng(0)
    g = Groups(rng.normal(0, 10, (20, 2)), rng.uniform(-np.pi, np.pi, 20),
               rng.uniform(0.2, 6.0, (20, 2)))
    s = np.linspace(-1.0, 1.0, 401)
    for p in rng.normal(0, 15, (10, 2)):
        d = g.distance(p)
        for i in range(len(g)):
            c, sn = np.cos(g.yaw[i]), np.sin(g.yaw[i])
            u, v = np.meshgrid(s * g.half[i, 0], s * g.half[i, 1])
            pts = g.xy[i] + np.stack([u * c - v * sn, u * sn + v * c], -1).reshape(-1, 2)
            loc = g.local(p, np.array([i]))[:, 0]
            inside = (np.abs(loc) <= g.half[i]).all()
            brute = 0.0 if inside else np.hypot(*(pts - p).T).min()
            assert abs(d[i] - brute) < 0.05 * g.half[i].max() + 1e-9
        assert np.array_equal(g.distance(p, np.array([3, 7])), d[[3, 7]])
