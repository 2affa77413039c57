"""Top-down (bird's-eye) rendering with OpenCV: lanes, markings, crosswalks, sidewalks, props,
light states, stop signs, actors and the route. A pure function of a map, a snapshot and a view.
The static layer is drawn once per view scale and cached by `TopDownRenderer`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sim.geometry import box_corners
from sim.map import Map, PropKind
from sim.markings import LaneLine, band, crosswalk_stripes, lane_lines
from sim.types import ActorKind, LaneKind, LightState

BGR = {
    "grass": (70, 110, 80), "road": (90, 90, 90), "junction": (95, 95, 95), "bike": (80, 120, 60),
    "parking": (75, 75, 75), "sidewalk": (170, 170, 165), "white": (235, 235, 235),
    "yellow": (40, 200, 230), "building": (120, 130, 160), "tree": (40, 120, 40),
    "pole": (60, 60, 60), "parked": (140, 120, 110), "vehicle": (200, 120, 40),
    "ego": (40, 60, 230), "pedestrian": (40, 220, 240), "bicycle": (200, 60, 200),
    "route": (255, 200, 0), "stop": (30, 30, 200), "static": (60, 140, 230),  # scenario props
}
LIGHT_BGR = {LightState.GREEN: (60, 200, 60), LightState.YELLOW: (30, 210, 240),
             LightState.RED: (40, 40, 230), LightState.NONE: (80, 80, 80)}


@dataclass(frozen=True)
class View:
    """A top-down view: image size (px), metres per pixel, and the world point at its centre."""

    width: int = 600
    height: int = 600
    m_per_px: float = 0.25
    center: tuple[float, float] = (0.0, 0.0)


class TopDownRenderer:
    """Draws `Map`s from above. Static layers are cached per (map, scale)."""

    def __init__(self, world_map: Map, px_per_m: float = 4.0):
        self.map = world_map
        self.px_per_m = px_per_m
        lo, hi = world_map.bounds
        self.origin = lo
        size = np.ceil((hi - lo) * px_per_m).astype(int)
        self.static = self._draw_static(int(size[0]), int(size[1]))

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World xy (..., 2) m to static-layer pixel coordinates (..., 2), int32 fixed point x16."""
        return np.round((np.asarray(xy) - self.origin) * self.px_per_m * 16).astype(np.int32)

    def _poly(self, img: np.ndarray, pts: np.ndarray, colour: tuple, closed: bool = True) -> None:
        cv2.fillPoly(img, [self.to_px(pts)], colour, cv2.LINE_AA, shift=4)

    def _line(self, img, pts, colour, thickness=1, dashed=False) -> None:
        px = self.to_px(pts)
        pieces = LaneLine(px, dashed, False).dashes()
        cv2.polylines(img, pieces, False, colour, thickness, cv2.LINE_AA, shift=4)

    def _draw_static(self, w: int, h: int) -> np.ndarray:
        m = self.map
        lt = m.lanes
        img = np.empty((h, w, 3), np.uint8)
        img[:] = BGR["grass"]
        for sw in m.sidewalks:
            self._band(img, sw.polyline, sw.width_m, BGR["sidewalk"])
        g = m.walk_graph
        width = m.sidewalks[0].width_m if m.sidewalks else 0.0
        for (a, b), cw in zip(g.edges, g.edge_crosswalk, strict=True):
            if cw < 0:  # sidewalk edges, corners included: a band with round joints
                self._line(img, g.nodes[[a, b]], BGR["sidewalk"],
                           max(round(width * self.px_per_m), 1))
        for j in m.junctions:
            self._poly(img, j.polygon, BGR["junction"])
        colour = {LaneKind.DRIVING: BGR["road"], LaneKind.BIKE: BGR["bike"],
                  LaneKind.PARKING: BGR["parking"]}
        for i in range(len(lt)):
            self._band(img, lt.polyline(i), float(lt.width[i]), colour[LaneKind(lt.kind[i])])
        for strip in crosswalk_stripes(m):
            self._poly(img, strip, BGR["white"])
        for line in lane_lines(m):
            self._line(img, line.points, BGR["yellow"] if line.yellow else BGR["white"], 1,
                       dashed=line.dashed)
        for x in m.lights:
            self._line(img, x.stop_line, BGR["white"], 2)
        for x in m.stop_signs:
            self._line(img, x.stop_line, BGR["white"], 2)
        pk = m.props
        for kind, name in ((PropKind.BUILDING, "building"), (PropKind.PARKED_CAR, "parked")):
            sel = pk.kind == kind
            if sel.any():
                corners = box_corners(pk.center[sel], pk.yaw[sel], pk.size[sel, 0], pk.size[sel, 1])
                cv2.fillPoly(img, list(self.to_px(corners)), BGR[name], cv2.LINE_AA, shift=4)
        for kind, name, r in ((PropKind.TREE, "tree", 1.5), (PropKind.POLE, "pole", 0.4)):
            for c in pk.center[pk.kind == kind]:
                cv2.circle(img, tuple(self.to_px(c)), int(r * self.px_per_m * 16), BGR[name], -1,
                           cv2.LINE_AA, shift=4)
        for x in m.stop_signs:
            cv2.circle(img, tuple(self.to_px(x.sign_xy)), int(0.8 * self.px_per_m * 16),
                       BGR["stop"], -1, cv2.LINE_AA, shift=4)
        return img

    def _band(self, img: np.ndarray, pts: np.ndarray, width: float, colour: tuple) -> None:
        self._poly(img, band(pts, width), colour)

    def render(self, view: View, actors: dict | None = None, light_states: np.ndarray | None = None,
               route: np.ndarray | None = None) -> np.ndarray:
        """An RGB image (view.height, view.width, 3) uint8.

        actors: dict of arrays `xy` (N, 2), `heading` (N,), `length` (N,), `width` (N,),
        `kind` (N,) ActorKind, `ego` (N,) bool. light_states: (n_lights,) LightState.
        route: (M, 2) world points.
        """
        img = self.static.copy()
        m = self.map
        if light_states is not None:
            for x, st in zip(m.lights, light_states, strict=True):
                cv2.circle(img, tuple(self.to_px(x.pole_xy)), int(0.9 * self.px_per_m * 16),
                           LIGHT_BGR[LightState(int(st))], -1, cv2.LINE_AA, shift=4)
                self._line(img, x.stop_line, LIGHT_BGR[LightState(int(st))], 2)
        if route is not None and len(route) > 1:
            self._line(img, route, BGR["route"], 2)
        if actors is not None and len(actors["xy"]):
            corners = box_corners(actors["xy"], actors["heading"], actors["length"],
                                  actors["width"])
            px = self.to_px(corners)
            for k in range(len(px)):
                if actors["ego"][k]:
                    col = BGR["ego"]
                else:
                    col = BGR[ActorKind(int(actors["kind"][k])).name.lower()]
                cv2.fillPoly(img, [px[k]], col, cv2.LINE_AA, shift=4)
                nose = (px[k][0] + px[k][1]) // 2
                cv2.line(img, tuple(((px[k][0] + px[k][3]) // 2 + nose) // 2), tuple(nose),
                         (255, 255, 255), 1, cv2.LINE_AA, shift=4)
        return self._crop(img, view)

    def render_world(self, world, view: View, route: np.ndarray | None = None) -> np.ndarray:
        """`render` of a `sim.world.World`'s actors (the ego marked) and light states."""
        a = world.actors()
        actors = {"xy": a.xy, "heading": a.heading, "length": a.length, "width": a.width,
                  "kind": a.kind, "ego": a.id == 0}
        return self.render(view, actors, world.light_state, route)

    def _crop(self, img: np.ndarray, view: View) -> np.ndarray:
        scale = 1.0 / (view.m_per_px * self.px_per_m)
        c = (np.asarray(view.center) - self.origin) * self.px_per_m
        mat = np.array([[scale, 0, view.width / 2 - scale * c[0]],
                        [0, scale, view.height / 2 - scale * c[1]]])
        out = cv2.warpAffine(img, mat, (view.width, view.height), flags=cv2.INTER_AREA,
                             borderValue=BGR["grass"])
        return out[:, :, ::-1].copy()
