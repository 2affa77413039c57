"""Type checks of a frozen config dataclass's fields against their annotations, so that a
config read from JSON fails up front, naming the field and the value, instead of deep inside
a run ("abc" as a seed, "30" as a vehicle count, "no" as a flag, a string as a resolution).

Checked: bool, int (not bool), float (an int or float, not bool, finite), str, tuple[X, ...]
and tuple[X, Y] (element by element), `X | None`; any other annotation by isinstance of its
class. Returns quietly when every field matches.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from functools import cache
from typing import Any


def _fails(value: Any, hint: Any) -> bool:
    """Whether `value` does not match the type `hint`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return all(_fails(value, a) for a in args)
    if hint is type(None):
        return value is not None
    if hint is Any:
        return False
    if hint is bool:
        return not isinstance(value, bool)
    if hint is int:
        return not isinstance(value, int) or isinstance(value, bool)
    if hint is float:
        return (not isinstance(value, int | float) or isinstance(value, bool)
                or not math.isfinite(value))
    if origin is tuple:
        if not isinstance(value, tuple):
            return True
        if len(args) == 2 and args[1] is Ellipsis:
            return any(_fails(v, args[0]) for v in value)
        return len(value) != len(args) or any(
            _fails(v, a) for v, a in zip(value, args, strict=True))
    if origin is not None:  # another generic (dict[...], list[...]): its container only
        return not isinstance(value, origin)
    return isinstance(hint, type) and not isinstance(value, hint)


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def check_field_types(obj: Any) -> None:
    """Raise ValueError "<Class>: <field> = <value!r> must be <annotation>" for the first field
    of the dataclass instance `obj` whose value does not match its annotation."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        value, hint = getattr(obj, f.name), hints[f.name]
        if _fails(value, hint):
            want = getattr(hint, "__name__", None) if typing.get_origin(hint) is None else None
            raise ValueError(f"{type(obj).__name__}: {f.name} = {value!r} must be "
                             f"{want or str(hint).replace('typing.', '')}")


__all__ = ["check_field_types"]
