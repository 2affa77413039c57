"""Configs from JSON: `from_mapping` / `from_file` build a frozen config dataclass from a JSON
object, and `check_field_types` checks a dataclass instance's fields against their
annotations, so that a bad config fails up front, naming the key and the value, instead of
deep inside a run ("abc" as a seed, "30" as a vehicle count, "no" as a flag, a string as a
resolution, a misspelt key).

Checked: bool, int (not bool), float (an int or float, not bool, finite), str, tuple[X, ...]
and tuple[X, Y] (element by element), `X | None`; any other annotation by isinstance of its
class (a generic such as dict[str, float] by its container only).
"""

from __future__ import annotations

import dataclasses
import json
import math
import reprlib
import types
import typing
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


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


def _check(owner: str, name: str, value: Any, hint: Any) -> None:
    """Raise ValueError "<owner>: <name> = <value!r> must be <annotation>" on a mismatch."""
    if _fails(value, hint):
        want = getattr(hint, "__name__", None) if typing.get_origin(hint) is None else None
        raise ValueError(f"{owner}: {name} = {value!r} must be "
                         f"{want or str(hint).replace('typing.', '')}")


def check_field_types(obj: Any) -> None:
    """Raise ValueError "<Class>: <field> = <value!r> must be <annotation>" for the first field
    of the dataclass instance `obj` whose value does not match its annotation."""
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        _check(type(obj).__name__, f.name, getattr(obj, f.name), hints[f.name])


def _from_json(value: Any, hint: Any, path: str) -> Any:
    """`value` shaped for the annotation `hint`: a mapping for a dataclass (or a union holding
    one) built by `_build`, a list for a tuple made a tuple (element-wise); else as it is."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        for a in args:
            shaped = _from_json(value, a, path)
            if shaped is not value:
                return shaped
    elif dataclasses.is_dataclass(hint) and isinstance(value, Mapping):
        return _build(hint, value, path)
    elif origin is tuple and isinstance(value, list | tuple):
        if len(args) == 2 and args[1] is Ellipsis:
            args = (args[0],) * len(value)
        if len(args) == len(value):
            return tuple(_from_json(v, a, f"{path}[{i}]")
                         for i, (v, a) in enumerate(zip(value, args, strict=True)))
        return tuple(value)  # the wrong length: the type check names it
    return value


@contextmanager
def _prefixed(prefix: str) -> Iterator[None]:
    """A ValueError raised inside gets "<prefix>: " before its message (none when empty)."""
    try:
        yield
    except ValueError as e:
        if not prefix:
            raise
        raise ValueError(f"{prefix}: {e}") from None


def _build(cls: type[T], data: Any, path: str) -> T:
    """`cls` from the mapping `data`; `path` is its dotted key in the outer config ("" at the
    top), which the messages name."""
    prefix = f"{path}." if path else ""
    if not isinstance(data, Mapping):
        raise ValueError(f"{cls.__name__}: {path or 'config'} = {data!r} must be a JSON object "
                         f"of {cls.__name__} fields")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = _hints(cls)
    kw: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise ValueError(f"{cls.__name__}: unknown key {prefix + str(key)!r} (value "
                             f"{value!r}); known: {sorted(fields)}")
        kw[key] = _from_json(value, hints[key], prefix + key)
        _check(cls.__name__, prefix + key, kw[key], hints[key])
    missing = [n for n, f in fields.items() if n not in kw
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ValueError(f"{cls.__name__}: missing keys {[prefix + n for n in missing]}")
    with _prefixed(path):  # a range check of a nested config: say where it sits
        return cls(**kw)


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str = "") -> T:
    """The frozen dataclass `cls` built from `data` (a JSON object, or `dataclasses.asdict` of
    one): the inverse of `asdict` through JSON.

    Accepted: any subset of the fields (the rest keep their defaults; a field without a
    default must be given); a list where the annotation is a tuple (made a tuple, element by
    element, recursively); a mapping where the annotation is a dataclass, or a union holding
    one such as `X | None` (built the same way); values already of the field's type. Every
    given value is checked against its annotation before `cls` runs its own `__post_init__`
    range checks. Anything else raises ValueError naming the class, the key (dotted for a
    nested config, e.g. `traffic.vehicles`), the value and what is allowed (the known keys,
    the wanted type); `where` (e.g. a file path) prefixes every message.
    """
    with _prefixed(where):
        return _build(cls, data, "")


def read_json_object(path: str | Path) -> dict[str, Any]:
    """The JSON object in the file `path`; ValueError naming the file when it cannot be read,
    is no JSON or holds something else."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:  # ValueError: JSONDecodeError, UnicodeDecodeError
        raise ValueError(f"{path}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: must hold a JSON object, not {reprlib.repr(data)}")
    return data


def from_file(cls: type[T], path: str | Path) -> T:
    """`cls` from the JSON object in the file `path` (`from_mapping`); every error names the
    file."""
    return from_mapping(cls, read_json_object(path), where=str(path))


__all__ = ["check_field_types", "from_file", "from_mapping", "read_json_object"]
