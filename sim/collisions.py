"""Collision detection: a vectorised sweep-and-prune broad phase over actor boxes, pymunk for the
exact narrow phase (actor-actor shape pairs) and for static geometry (props in a pymunk space
with its spatial index). Reports the start of each contact as a `CollisionEvent`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from sim.actors import ActorTable
from sim.geometry import box_corners
from sim.map import Map, PropKind
from sim.types import ActorKind, Controller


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
        self.contacts: set[tuple[int, int]] = set()

    def _shape(self, table: ActorTable, r: int) -> pymunk.Shape:
        aid = int(table.id[r])
        entry = self._shapes.get(aid)
        if entry is None:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            if table.kind[r] == ActorKind.PEDESTRIAN:
                shape = pymunk.Circle(body, float(table.width[r]) / 2)
            else:
                shape = pymunk.Poly.create_box(body, (float(table.length[r]),
                                                      float(table.width[r])))
            entry = self._shapes[aid] = (body, shape)  # the shape only weakly holds its body
        body, shape = entry
        body.position = (float(table.xy[r, 0]), float(table.xy[r, 1]))
        body.angle = float(table.heading[r])
        shape.cache_bb()  # refresh the transformed vertices used by the narrow phase
        return shape

    def detect(self, table: ActorTable, t: float, static_rows: np.ndarray) -> list[CollisionEvent]:
        """New contacts at time t (s) among actors of `table`, and of `static_rows` (row indices:
        actors not bound to lanes, such as the ego) against static props."""
        now: set[tuple[int, int]] = set()
        events: list[CollisionEvent] = []
        n = len(table)
        if n > 1:
            c, s = np.abs(np.cos(table.heading)), np.abs(np.sin(table.heading))
            hl, hw = table.length / 2, table.width / 2
            ext = np.stack([c * hl + s * hw, s * hl + c * hw], axis=1)
            lo, hi = table.xy - ext, table.xy + ext
            order = np.argsort(lo[:, 0], kind="stable")
            lo_x = lo[order, 0]
            end = np.searchsorted(lo_x, hi[order, 0], side="right")
            counts = np.maximum(end - np.arange(n) - 1, 0)
            total = int(counts.sum())
            if total:
                a = np.repeat(np.arange(n), counts)
                starts = np.cumsum(counts) - counts
                b = a + 1 + (np.arange(total) - np.repeat(starts, counts))
                a, b = order[a], order[b]
                keep = (lo[a, 1] <= hi[b, 1]) & (lo[b, 1] <= hi[a, 1])
                both_walk = (table.kind[a] == ActorKind.PEDESTRIAN) & (
                    table.kind[b] == ActorKind.PEDESTRIAN)
                keep &= ~both_walk
                for i, j in zip(a[keep], b[keep], strict=True):
                    p = _contact(self._shape(table, i), self._shape(table, j))
                    if p is not None:
                        self._note(now, events, table, t, int(i), int(table.id[j]),
                                   ActorKind(int(table.kind[j])), float(table.speed[j]), p)
        for r in static_rows:
            shape = self._shape(table, int(r))
            for hit in self.space.shape_query(shape):
                k = hit.shape.prop_index
                p = hit.contact_point_set.points[0].point_a if hit.contact_point_set.points \
                    else shape.body.position
                self._note(now, events, table, t, int(r), static_id(k),
                           ActorKind(int(self.prop_kind[k])), 0.0, p)
        self.contacts = now
        if len(self._shapes) > 4 * max(n, 16):
            alive = set(table.id.tolist())
            self._shapes = {k: v for k, v in self._shapes.items() if k in alive}
        return events

    def _note(self, now: set, events: list, table: ActorTable, t: float, r: int, id_b: int,
              kind_b: ActorKind, speed_b: float, p) -> None:
        id_a = int(table.id[r])
        pair = (min(id_a, id_b), max(id_a, id_b))
        now.add(pair)
        if pair not in self.contacts:
            events.append(CollisionEvent(t, id_a, ActorKind(int(table.kind[r])), id_b, kind_b,
                                         (float(p.x), float(p.y)), float(table.speed[r]), speed_b))


def _contact(a: pymunk.Shape, b: pymunk.Shape) -> pymunk.Vec2d | None:
    """The first contact point of two shapes, or None. Calls Chipmunk's cpShapesCollide
    directly: pymunk 7.4's `Shape.shapes_collide` asserts when the shapes do not touch."""
    pts = _cp.cpShapesCollide(a._shape, b._shape)
    if pts.count == 0:
        return None
    return pymunk.Vec2d(pts.points[0].pointA.x, pts.points[0].pointA.y)


def free_rows(table: ActorTable) -> np.ndarray:
    """Rows whose motion is not lane-bound (ego, scripted): these are checked against props."""
    return np.flatnonzero((table.controller == Controller.EGO) |
                          (table.controller == Controller.SCRIPT))
