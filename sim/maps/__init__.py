"""Map builders, registered by name: `build_map("urban", seed=0, blocks_x=3)`.

Each builder is a function `(seed, params) -> Map` with a frozen params dataclass whose
`__post_init__` rejects out-of-range values, naming the field and the value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from sim.map import Map

MAP_BUILDERS: dict[str, tuple[Callable[[int, Any], Map], type]] = {}


def register_map(name: str, params: type) -> Callable:
    """Decorator: register a builder `fn(seed, params) -> Map` under `name`."""

    def wrap(fn: Callable[[int, Any], Map]) -> Callable[[int, Any], Map]:
        if name in MAP_BUILDERS:
            raise ValueError(f"map builder {name!r} is registered twice")
        MAP_BUILDERS[name] = (fn, params)
        return fn

    return wrap


def map_params(name: str, overrides: dict | None = None) -> Any:
    """The params dataclass of map `name` with `overrides` applied (unknown keys rejected)."""
    if name not in MAP_BUILDERS:
        raise ValueError(f"unknown map {name!r}; known: {sorted(MAP_BUILDERS)}")
    cls = MAP_BUILDERS[name][1]
    fields = {f.name for f in dataclasses.fields(cls)}
    for key in overrides or {}:
        if key not in fields:
            raise ValueError(f"map {name!r}: unknown parameter {key!r}; known: {sorted(fields)}")
    return cls(**(overrides or {}))


def build_map(name: str, seed: int = 0, **overrides: Any) -> Map:
    """Build map `name` from `seed` and parameter overrides."""
    params = map_params(name, overrides)
    return MAP_BUILDERS[name][0](seed, params)


def check_range(owner: str, key: str, value: float, lo: float, hi: float) -> None:
    """Raise a ValueError naming `owner.key` when `value` is outside [lo, hi]."""
    if not lo <= value <= hi:
        raise ValueError(f"{owner}: parameter {key!r} = {value!r} is out of range [{lo}, {hi}]")


from sim.maps import highway, residential, rural, urban  # noqa: E402,F401  (registration)

__all__ = ["MAP_BUILDERS", "build_map", "check_range", "map_params", "register_map"]
