"""Collision detection: a vectorised sweep-and-prune broad phase over actor boxes, pymunk for the
exact narrow phase (actor-actor shape pairs) and for static geometry (props in a pymunk space
with its spatial index). Reports the start of each contact as a `CollisionEvent`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from sim.actors import ActorTable
from sim.geometry import box_corners
from sim.map import Map, PropKind
from sim.types import ActorKind


@dataclass(frozen=True)
class CollisionEvent:
    """Two things started touching at time `t_s`. Static things have id -1 - prop index."""

    t_s: float
    id_a: int
    kind_a: ActorKind
    id_b: int
    kind_b: ActorKind
    xy: tuple[float, float]
    speed_a_mps: float
    speed_b_mps: float


def static_id(prop_index: int) -> int:
    """The (negative) id of a static prop in collision events."""
    return -1 - prop_index


class CollisionDetector:
    """Finds actor-actor and actor-static contacts at each step."""

    def __init__(self, world_map: Map):
        self.space = pymunk.Space()
        props = world_map.props
        self.prop_kind = np.where(props.kind == PropKind.PARKED_CAR, ActorKind.VEHICLE,
                                  ActorKind.STATIC)
        body = self.space.static_body
        for i in range(len(props)):
            cx, cy = props.center[i]
            if props.kind[i] in (PropKind.TREE, PropKind.POLE):
                shape = pymunk.Circle(body, float(props.size[i, 0]) / 2, (float(cx), float(cy)))
            else:
                c = box_corners(props.center[i:i + 1], props.yaw[i:i + 1], props.size[i:i + 1, 0],
                                props.size[i:i + 1, 1])[0]
                shape = pymunk.Poly(body, [tuple(map(float, p)) for p in c])
            shape.prop_index = i
            self.space.add(shape)
        self._shapes: dict[int, tuple[pymunk.Body, pymunk.Shape]] = {}
        self._clearance_map(world_map)
        self.contacts: set[tuple[int, int]] = set()

    def _clearance_map(self, world_map: Map) -> None:
        """Distance (m) from each 0.5 m cell to the nearest prop, so that an actor far from
        every prop skips the pymunk query (a distance transform of the rasterised props)."""
        self.cell = 0.5
        lo, hi = world_map.bounds
        self.origin = lo
        w, h = np.ceil((hi - lo) / self.cell).astype(int) + 1
        mask = np.full((h, w), 255, np.uint8)
        props = world_map.props
        if len(props):
            corners = box_corners(props.center, props.yaw, props.size[:, 0], props.size[:, 1])
            px = np.round((corners - lo) / self.cell).astype(np.int32)
            for poly in px:  # one by one: a single fillPoly would leave overlaps unfilled
                cv2.fillConvexPoly(mask, poly, 0)
        self.clearance = cv2.distanceTransform(mask, cv2.DIST_L2, 5) * self.cell - self.cell

    def clear_of_props(self, xy: np.ndarray, radius_m: float) -> bool:
        """Whether a disc of `radius_m` at `xy` (2,) surely touches no prop."""
        j, i = int((xy[0] - self.origin[0]) / self.cell), int((xy[1] - self.origin[1]) / self.cell)
        if not (0 <= i < self.clearance.shape[0] and 0 <= j < self.clearance.shape[1]):
            return True
        return bool(self.clearance[i, j] > radius_m)

    def _shape(self, aid: int, is_walker: bool, xy: np.ndarray, heading: float, length: float,
               width: float) -> pymunk.Shape:
        """The pymunk shape of actor `aid`, moved to its pose (shapes are kept per id)."""
        entry = self._shapes.get(aid)
        if entry is None:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            if is_walker:
                shape = pymunk.Circle(body, width / 2)
            else:
                shape = pymunk.Poly.create_box(body, (length, width))
            entry = self._shapes[aid] = (body, shape)  # the shape only weakly holds its body
        body, shape = entry
        body.position = (float(xy[0]), float(xy[1]))
        body.angle = heading
        shape.cache_bb()  # refresh the transformed vertices used by the narrow phase
        return shape

    def detect(self, ids: np.ndarray, xy: np.ndarray, heading: np.ndarray, length: np.ndarray,
               width: np.ndarray, is_walker: np.ndarray, free_rows: np.ndarray, t: float,
               table: Callable[[], ActorTable]) -> list[CollisionEvent]:
        """New contacts at time t (s) among N actors given by ids (N,), xy (N, 2) m, heading
        (N,) rad, length / width (N,) m and is_walker (N,) bool (walkers are circles and do not
        collide with each other), plus contacts of the `free_rows` (actors not bound to lanes,
        such as the ego) with static props. `table()` gives the actor table for the events."""
        now: set[tuple[int, int]] = set()
        hits: list[tuple[int, int, pymunk.Vec2d]] = []
        n = len(ids)

        def shape(r: int) -> pymunk.Shape:
            return self._shape(int(ids[r]), bool(is_walker[r]), xy[r], float(heading[r]),
                               float(length[r]), float(width[r]))

        if n > 1:
            c, s = np.abs(np.cos(heading)), np.abs(np.sin(heading))
            hl, hw = length / 2, width / 2
            ex, ey = c * hl + s * hw, s * hl + c * hw
            lo_x, hi_x = xy[:, 0] - ex, xy[:, 0] + ex
            order = np.argsort(lo_x, kind="stable")
            end = np.searchsorted(lo_x[order], hi_x[order], side="right")
            counts = np.maximum(end - np.arange(n) - 1, 0)
            total = int(counts.sum())
            if total:
                a = np.repeat(np.arange(n), counts)
                starts = np.cumsum(counts) - counts
                b = a + 1 + (np.arange(total) - np.repeat(starts, counts))
                a, b = order[a], order[b]
                keep = np.abs(xy[a, 1] - xy[b, 1]) <= ey[a] + ey[b]
                keep &= ~(is_walker[a] & is_walker[b])
                for i, j in zip(a[keep].tolist(), b[keep].tolist(), strict=True):
                    p = _contact(shape(i), shape(j))
                    if p is not None:
                        hits.append((i, j, p))
        for r in free_rows.tolist():
            if self.clear_of_props(xy[r], 0.5 * float(np.hypot(length[r], width[r]))):
                continue
            sh = shape(r)
            for hit in self.space.shape_query(sh):
                pts = hit.contact_point_set.points
                hits.append((r, static_id(hit.shape.prop_index),
                             pts[0].point_a if pts else sh.body.position))
        events = []
        if hits:
            tab = table()
            for r, other, p in hits:
                if other >= 0:
                    id_b, kind_b, v_b = int(tab.id[other]), int(tab.kind[other]), tab.speed[other]
                else:
                    id_b, kind_b, v_b = other, int(self.prop_kind[-1 - other]), 0.0
                id_a = int(tab.id[r])
                pair = (min(id_a, id_b), max(id_a, id_b))
                now.add(pair)
                if pair not in self.contacts:
                    events.append(CollisionEvent(
                        t, id_a, ActorKind(int(tab.kind[r])), id_b, ActorKind(kind_b),
                        (float(p.x), float(p.y)), float(tab.speed[r]), float(v_b)))
        self.contacts = now
        if len(self._shapes) > 4 * max(n, 16):
            alive = set(ids.tolist())
            self._shapes = {k: v for k, v in self._shapes.items() if k in alive}
        return events


def _contact(a: pymunk.Shape, b: pymunk.Shape) -> pymunk.Vec2d | None:
    """The first contact point of two shapes, or None. Calls Chipmunk's cpShapesCollide
    directly: pymunk 7.4's `Shape.shapes_collide` asserts when the shapes do not touch."""
    pts = _cp.cpShapesCollide(a._shape, b._shape)
    if pts.count == 0:
        return None
    return pymunk.Vec2d(pts.points[0].pointA.x, pts.points[0].pointA.y)
