"""The top-down view draws every actor kind, scenario props (static actors) included: a
prop's colour was missing and `--video` raised KeyError 'static'."""

from __future__ import annotations

import numpy as np

from scenarios.toolkit import standing
from sim.config import WorldConfig
from sim.route import random_route
from sim.topdown import BGR, TopDownRenderer, View
from sim.types import ActorKind
from sim.world import World


def test_a_static_prop_is_drawn_in_its_colour():
    assert {k.name.lower() for k in ActorKind} <= set(BGR)
    world = World(WorldConfig(map="urban", vehicles_count=0, pedestrians_count=0))
    route = random_route(world.map, np.random.default_rng(0), 100.0)
    world.reset(0, route.points[0], float(route.heading[0]))
    heading = float(route.heading[0])
    xy = route.points[0] + 8.0 * np.array([np.cos(heading), np.sin(heading)])
    standing(world, ActorKind.STATIC, xy, heading, (2.0, 2.0, 1.8))
    view = View(200, 200, 0.25, (float(world.ego.x), float(world.ego.y)))
    img = TopDownRenderer(world.map).render_world(world, view)
    rgb = BGR["static"][::-1]  # the palette is BGR, the image RGB
    assert np.all(img == rgb, axis=-1).sum() > 20
