"""Route files in the CARLA Leaderboard 2.0 XML schema (REFERENCE.md section 4): read and write.

```
<routes>
  <route id="0" town="urban:3">
    <weathers><weather route_percentage="0" cloudiness="5.0" .../>...</weathers>
    <waypoints><position x="..." y="..." z="..."/>...</waypoints>
    <scenarios>
      <scenario name="HardBreakRoute_1" type="HardBreakRoute">
        <trigger_point x="..." y="..." z="..." yaw="..."/>
        <flow_speed value="10"/> <source_dist_interval from="20" to="50"/> <start x= y= z=/>
      </scenario>
    </scenarios>
  </route>
</routes>
```
Our maps are named in `town` as `"<map>:<seed>"`, optionally with map parameters:
`"urban:3:blocks_x=4:blocks_y=3"` (`town_map`). CARLA towns (`Town12`) read fine; resolving them
to a map raises a clear ValueError. Coordinates are our world frame (m; x, y as highway-env, z up)
and yaw is in degrees, positive turning right like our headings (CARLA's convention too).

A malformed file raises `RouteFileError` naming the file, the line, the element and the attribute.
Parsing uses the standard library's expat with ElementTree's TreeBuilder, recording each element's
line.

A scenario counts only if its trigger point lies within 2 m and 10 degrees of the densified route
(the leaderboard's rule): `dense_route`, `scenarios_on_route`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any
from xml.parsers import expat
from xml.sax.saxutils import quoteattr

import numpy as np

from sim.map import Map
from sim.maps import MAP_BUILDERS, build_map, map_params
from sim.route import Route, plan_route_through
from sim.sensors.weather import Weather, keyframes_from_xml

Scalar = bool | int | float | str
TRIGGER_DIST_M = 2.0  # leaderboard: a trigger point counts within this distance of the route
TRIGGER_YAW_DEG = 10.0  # ... and within this heading difference
OUR_MAPS: tuple[str, ...] = ("urban", "residential", "rural", "highway")


class RouteFileError(ValueError):
    """A malformed route file: `path`, `line` (1-based), `element` (tag or None), `attribute`
    (or None) and the `problem`, all in the message."""

    def __init__(self, path: str, line: int, element: str | None, attribute: str | None,
                 problem: str):
        self.path, self.line, self.element, self.attribute = path, line, element, attribute
        where = f"{path}, line {line}" if line > 0 else path
        if element is not None:
            where += f", element <{element}>"
        if attribute is not None:
            where += f", attribute {attribute!r}"
        super().__init__(f"{where}: {problem}")


def parse_scalar(raw: str) -> Scalar:
    """A parameter string as int ("9"), float ("16.6"), bool ("true" / "false", any case) or the
    string itself."""
    text = raw.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return raw


def format_scalar(value: Scalar) -> str:
    """The inverse of `parse_scalar`: floats as `repr` (exact round trip), bools lower case."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


@dataclass(frozen=True)
class ParamValue:
    """One scenario parameter, in one of the three forms of the schema: `value` (`<p value=.../>`,
    parsed by `parse_scalar`), `range` (`<p from=.. to=../>`, numbers) or `point`
    (`<p x=.. y=.. z=../>`, m). `extra` keeps any other attributes (e.g. a point's `yaw`) as
    (name, parsed value) pairs in file order."""

    value: Scalar | None = None
    range: tuple[float, float] | None = None
    point: tuple[float, float, float] | None = None
    extra: tuple[tuple[str, Scalar], ...] = ()

    def __post_init__(self) -> None:
        given = sum(x is not None for x in (self.value, self.range, self.point))
        if given != 1:
            raise ValueError(f"ParamValue needs exactly one of value / range / point, got {self}")

    def plain(self) -> Scalar | tuple[float, ...]:
        """The parameter as a plain Python value: the scalar, the (from, to) pair or the (x, y,
        z) point."""
        if self.value is not None:
            return self.value
        return tuple(self.range) if self.range is not None else tuple(self.point)

    @property
    def kind(self) -> str:
        """"value", "range" or "point"."""
        return "value" if self.value is not None else "range" if self.range is not None \
            else "point"

    def attrs(self) -> dict[str, str]:
        """The XML attributes (strings) of this parameter."""
        if self.value is not None:
            out = {"value": format_scalar(self.value)}
        elif self.range is not None:
            out = {"from": format_scalar(self.range[0]), "to": format_scalar(self.range[1])}
        else:
            assert self.point is not None
            out = dict(zip("xyz", (format_scalar(float(c)) for c in self.point), strict=True))
        out.update((k, format_scalar(v)) for k, v in self.extra)
        return out

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict: {"value": v} | {"from": a, "to": b} | {"x", "y", "z"} + extras."""
        if self.value is not None:
            out: dict[str, Any] = {"value": self.value}
        elif self.range is not None:
            out = {"from": self.range[0], "to": self.range[1]}
        else:
            assert self.point is not None
            out = dict(zip("xyz", self.point, strict=True))
        out.update(self.extra)
        return out


@dataclass(frozen=True)
class ScenarioSpec:
    """A scenario of a route: its `name` (not necessarily unique: the leaderboard's own files
    repeat some), its leaderboard `type`, `trigger_point` (x, y, z m, yaw deg) and `params`
    (element name -> ParamValue, in file order)."""

    name: str
    type: str
    trigger_point: tuple[float, float, float, float]
    params: dict[str, ParamValue] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class RouteSpec:
    """A route of a route file: `id`, `town` (see `town_map`), `weathers` ((route percentage
    0..100, Weather) keyframes, sorted by percentage), `waypoints` (K, 3) x, y, z m (sparse
    keypoints; read-only) and `scenarios` in file order."""

    id: str
    town: str
    weathers: list[tuple[float, Weather]]
    waypoints: np.ndarray
    scenarios: list[ScenarioSpec]

    def __post_init__(self) -> None:
        wp = np.array(self.waypoints, dtype=float).reshape(-1, 3)
        wp.setflags(write=False)
        object.__setattr__(self, "waypoints", wp)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RouteSpec):
            return NotImplemented
        return (self.id == other.id and self.town == other.town
                and self.weathers == other.weathers
                and np.array_equal(self.waypoints, other.waypoints)
                and self.scenarios == other.scenarios)

    __hash__ = None  # type: ignore[assignment]  (mutable-looking fields; compare by value)

    def map_spec(self) -> tuple[str, int, dict[str, Scalar]]:
        """(map name, seed, params) of this route's town (see `town_map`)."""
        return town_map(self.town, self.id)

    def build_map(self) -> Map:
        """Build this route's map (ValueError for towns that are not ours)."""
        name, seed, params = self.map_spec()
        return build_map(name, seed, **params)


# ---- towns ------------------------------------------------------------------------------------
def town_map(town: str, route_id: str | int | None = None) -> tuple[str, int, dict[str, Scalar]]:
    """Split a `town` attribute `"<map>:<seed>[:key=value...]"` into (map name, seed, params).

    Raises ValueError for anything else, e.g. `route 0: town 'Town12' is not one of ours (urban,
    residential, rural, highway; written as 'urban:SEED')`; map parameters are validated by the
    map's params dataclass.
    """
    prefix = f"route {route_id}: " if route_id is not None else ""
    parts = town.split(":")
    if parts[0] not in MAP_BUILDERS:
        names = [m for m in OUR_MAPS if m in MAP_BUILDERS]
        names += sorted(set(MAP_BUILDERS) - set(names))
        raise ValueError(f"{prefix}town {town!r} is not one of ours ({', '.join(names)}; "
                         f"written as 'urban:SEED')")
    if len(parts) < 2 or not parts[1].strip().lstrip("-").isdigit():
        raise ValueError(f"{prefix}town {town!r}: the map seed is missing or not an integer "
                         f"(written as '{parts[0]}:SEED')")
    params: dict[str, Scalar] = {}
    for item in parts[2:]:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{prefix}town {town!r}: map parameter {item!r} is not KEY=VALUE")
        params[key.strip()] = parse_scalar(raw)
    try:
        map_params(parts[0], params)
    except ValueError as e:
        raise ValueError(f"{prefix}town {town!r}: {e}") from None
    return parts[0], int(parts[1]), params


def town_name(map_name: str, seed: int, params: dict[str, Scalar] | None = None) -> str:
    """The `town` attribute of a map: the inverse of `town_map`."""
    extra = "".join(f":{k}={format_scalar(v)}" for k, v in (params or {}).items())
    return f"{map_name}:{int(seed)}{extra}"


# ---- reading ----------------------------------------------------------------------------------
class _Reader:
    """Parses one file with expat into ElementTree elements, remembering each one's line."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        self.lines: dict[ET.Element, int] = {}

    def parse(self) -> ET.Element:
        try:
            data = Path(self.path).read_bytes()
        except OSError as e:
            raise RouteFileError(self.path, 0, None, None, f"cannot read: {e.strerror}") from None
        builder = ET.TreeBuilder()
        parser = expat.ParserCreate()

        def start(tag: str, attrs: dict[str, str]) -> None:
            self.lines[builder.start(tag, attrs)] = parser.CurrentLineNumber

        parser.StartElementHandler = start
        parser.EndElementHandler = builder.end
        try:
            parser.Parse(data, True)
        except expat.ExpatError as e:
            raise RouteFileError(self.path, e.lineno, None, None,
                                 f"broken XML: {expat.ErrorString(e.code)} (column "
                                 f"{e.offset + 1})") from None
        return builder.close()

    def error(self, el: ET.Element, attribute: str | None, problem: str) -> RouteFileError:
        return RouteFileError(self.path, self.lines.get(el, 0), el.tag, attribute, problem)

    def attr(self, el: ET.Element, name: str) -> str:
        if name not in el.attrib:
            raise self.error(el, name, "missing")
        return el.attrib[name]

    def number(self, el: ET.Element, name: str, default: float | None = None) -> float:
        if default is not None and name not in el.attrib:
            return default
        raw = self.attr(el, name)
        try:
            v = float(raw)
        except ValueError:
            raise self.error(el, name, f"{raw!r} is not a number") from None
        if not math.isfinite(v):
            raise self.error(el, name, f"{raw!r} is not a finite number")
        return v

    def children(self, el: ET.Element, allowed: Sequence[str]) -> None:
        for child in el:
            if child.tag not in allowed:
                raise self.error(child, None, f"unexpected element inside <{el.tag}>; "
                                 f"expected {', '.join(f'<{a}>' for a in allowed)}")

    # ---- elements ----
    def routes(self, root: ET.Element) -> list[RouteSpec]:
        if root.tag != "routes":
            raise self.error(root, None, "the root element must be <routes>")
        self.children(root, ("route",))
        out: list[RouteSpec] = []
        seen: set[str] = set()
        for el in root:
            spec = self.route(el)
            if spec.id in seen:
                raise self.error(el, "id", f"route id {spec.id!r} appears twice")
            seen.add(spec.id)
            out.append(spec)
        return out

    def route(self, el: ET.Element) -> RouteSpec:
        rid, town = self.attr(el, "id"), self.attr(el, "town")
        self.children(el, ("weathers", "waypoints", "scenarios"))
        for tag in ("weathers", "waypoints", "scenarios"):
            found = el.findall(tag)
            if len(found) > 1:
                raise self.error(found[1], None, f"route {rid!r} has more than one <{tag}>")
        wps = el.find("waypoints")
        if wps is None:
            raise self.error(el, None, f"route {rid!r} has no <waypoints>")
        self.children(wps, ("position",))
        points = [[self.number(p, "x"), self.number(p, "y"), self.number(p, "z", 0.0)]
                  for p in wps]
        if not points:
            raise self.error(wps, None, f"route {rid!r} has no <position>")
        weathers = el.find("weathers")
        if weathers is not None:
            self.children(weathers, ("weather",))
            for w in weathers:
                self.weather(w)
        scen = el.find("scenarios")
        scenarios: list[ScenarioSpec] = []
        if scen is not None:
            self.children(scen, ("scenario",))
            scenarios = [self.scenario(s) for s in scen]
        return RouteSpec(rid, town, keyframes_from_xml(el), np.array(points), scenarios)

    def weather(self, el: ET.Element) -> None:
        """Validate one <weather> element (the keyframes are then built by sim's
        `keyframes_from_xml`), naming the attribute at fault."""
        pct = self.number(el, "route_percentage", 0.0)
        if not 0.0 <= pct <= 100.0:
            raise self.error(el, "route_percentage", f"{pct!r} is outside 0..100")
        names = {f.name for f in fields(Weather)}
        for key, raw in el.attrib.items():
            if key == "route_percentage":
                continue
            if key not in names:
                raise self.error(el, key, "not a weather parameter; known: "
                                 + ", ".join(sorted(names)))
            try:
                Weather.from_xml_attrs({key: raw})
            except ValueError as e:
                raise self.error(el, key, str(e)) from None

    def scenario(self, el: ET.Element) -> ScenarioSpec:
        name, typ = self.attr(el, "name"), self.attr(el, "type")
        trig = el.findall("trigger_point")
        if not trig:
            raise self.error(el, None, f"scenario {name!r} has no <trigger_point>")
        if len(trig) > 1:
            raise self.error(trig[1], None, f"scenario {name!r} has more than one <trigger_point>")
        t = trig[0]
        point = (self.number(t, "x"), self.number(t, "y"), self.number(t, "z", 0.0),
                 self.number(t, "yaw"))
        params: dict[str, ParamValue] = {}
        for child in el:
            if child.tag == "trigger_point":
                continue
            if child.tag in params:
                raise self.error(child, None, f"parameter <{child.tag}> given twice in "
                                 f"scenario {name!r}")
            params[child.tag] = self.param(child)
        return ScenarioSpec(name, typ, point, params)

    def param(self, el: ET.Element) -> ParamValue:
        a = el.attrib
        if "value" in a:
            used = ("value",)
            pv: dict[str, Any] = {"value": parse_scalar(a["value"])}
        elif "from" in a or "to" in a:
            used = ("from", "to")
            pv = {"range": (self._num_scalar(el, "from"), self._num_scalar(el, "to"))}
        elif "x" in a or "y" in a:
            used = ("x", "y", "z")
            pv = {"point": (self.number(el, "x"), self.number(el, "y"),
                            self.number(el, "z", 0.0))}
        else:
            raise self.error(el, "value", "a parameter needs 'value', 'from'/'to' or "
                             "'x'/'y'/'z'")
        extra = tuple((k, parse_scalar(v)) for k, v in a.items() if k not in used)
        return ParamValue(extra=extra, **pv)

    def _num_scalar(self, el: ET.Element, name: str) -> float:
        raw = self.attr(el, name)
        v = parse_scalar(raw)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(el, name, f"{raw!r} is not a number")
        return v


def read_routes(path: str | Path) -> list[RouteSpec]:
    """All routes of a Leaderboard 2.0 route file, in file order. Raises RouteFileError (a
    ValueError) naming file, line, element and attribute when the file is malformed."""
    reader = _Reader(path)
    return reader.routes(reader.parse())


# ---- writing ----------------------------------------------------------------------------------
def _attrs(items: Iterable[tuple[str, str]]) -> str:
    return "".join(f" {k}={quoteattr(v)}" for k, v in items)


def routes_to_xml(routes: Sequence[RouteSpec]) -> str:
    """The route file text of `routes` (deterministic: same routes, same bytes). Weathers are
    written with every Weather field, so reading them back gives equal keyframes."""
    f = format_scalar
    out = ["<?xml version='1.0' encoding='utf-8'?>", "<routes>"]
    for r in routes:
        out.append(f"   <route{_attrs([('id', str(r.id)), ('town', r.town)])}>")
        out.append("      <weathers>")
        for pct, w in r.weathers:
            items = [("route_percentage", f(float(pct)))]
            items += [(fl.name, f(float(getattr(w, fl.name)))) for fl in fields(Weather)]
            out.append(f"         <weather{_attrs(items)}/>")
        out.append("      </weathers>")
        out.append("      <waypoints>")
        for x, y, z in r.waypoints:
            out.append(f"         <position{_attrs(zip('xyz', map(f, (x, y, z)), strict=True))}/>")
        out.append("      </waypoints>")
        out.append("      <scenarios>")
        for s in r.scenarios:
            out.append(f"         <scenario{_attrs([('name', s.name), ('type', s.type)])}>")
            tp = zip(("x", "y", "z", "yaw"), (f(float(v)) for v in s.trigger_point), strict=True)
            out.append(f"            <trigger_point{_attrs(tp)}/>")
            for pname, pv in s.params.items():
                out.append(f"            <{pname}{_attrs(pv.attrs().items())}/>")
            out.append("         </scenario>")
        out.append("      </scenarios>")
        out.append("   </route>")
    out.append("</routes>")
    return "\n".join(out) + "\n"


def write_routes(path: str | Path, routes: Sequence[RouteSpec]) -> None:
    """Write `routes` as a Leaderboard 2.0 route file (`read_routes(path) == routes` after)."""
    Path(path).write_text(routes_to_xml(routes), encoding="utf-8")


# ---- routes on a map --------------------------------------------------------------------------
def dense_route(route_spec: RouteSpec, world_map: Map) -> Route:
    """The route densified at 1 m on `world_map` through its keypoints (`plan_route_through`),
    starting in the direction of the first keypoint at least 1 m away."""
    wp = route_spec.waypoints[:, :2]
    heading = None
    for p in wp[1:]:
        d = p - wp[0]
        if math.hypot(*d) >= 1.0:
            heading = math.atan2(d[1], d[0])
            break
    try:
        return plan_route_through(world_map, wp, heading)
    except ValueError as e:
        raise ValueError(f"route {route_spec.id}: {e}") from None


@dataclass(frozen=True)
class PlacedScenario:
    """A scenario on the dense route: the dense point `index` matching its trigger point (the
    closest one that passes), at `distance_m` and `yaw_error_deg` from it."""

    scenario: ScenarioSpec
    index: int
    distance_m: float
    yaw_error_deg: float


@dataclass(frozen=True)
class DroppedScenario:
    """A scenario whose trigger point is not on the route, and why."""

    scenario: ScenarioSpec
    reason: str


def trigger_on_route(trigger_point: Sequence[float], dense: Route
                     ) -> tuple[int | None, float, float]:
    """Match a trigger point (x, y, z, yaw deg) to the dense route like the leaderboard: a route
    point within TRIGGER_DIST_M (2 m, in x-y) whose heading is within TRIGGER_YAW_DEG (10 deg).
    Returns (index of the closest such point or None, distance m, yaw error deg) where the last
    two are of the closest point overall when none matches."""
    x, y, _z, yaw = (float(v) for v in trigger_point)
    dist = np.hypot(dense.points[:, 0] - x, dense.points[:, 1] - y)
    dyaw = np.abs((np.degrees(dense.heading) - yaw + 180.0) % 360.0 - 180.0)
    ok = (dist < TRIGGER_DIST_M) & (dyaw < TRIGGER_YAW_DEG)
    if ok.any():
        i = int(np.flatnonzero(ok)[np.argmin(dist[ok])])
        return i, float(dist[i]), float(dyaw[i])
    j = int(np.argmin(dist))
    return None, float(dist[j]), float(dyaw[j])


def scenarios_on_route(route_spec: RouteSpec, dense: Route
                       ) -> tuple[list[PlacedScenario], list[DroppedScenario]]:
    """Split a route's scenarios (file order kept) into those on `dense` (trigger within 2 m and
    10 deg) and those dropped, with the reason."""
    kept: list[PlacedScenario] = []
    dropped: list[DroppedScenario] = []
    for s in route_spec.scenarios:
        i, d, e = trigger_on_route(s.trigger_point, dense)
        if i is None:
            dropped.append(DroppedScenario(s, f"route {route_spec.id}: scenario {s.name!r} "
                                              f"({s.type}) trigger point is off the route "
                                              f"(closest point {d:.1f} m away, yaw off by "
                                              f"{e:.0f} deg; needs < {TRIGGER_DIST_M:g} m and < "
                                              f"{TRIGGER_YAW_DEG:g} deg)"))
        else:
            kept.append(PlacedScenario(s, i, d, e))
    return kept, dropped


__all__ = ["OUR_MAPS", "TRIGGER_DIST_M", "TRIGGER_YAW_DEG", "DroppedScenario", "ParamValue",
           "PlacedScenario", "RouteFileError", "RouteSpec", "ScenarioSpec", "dense_route",
           "format_scalar", "parse_scalar", "read_routes", "routes_to_xml", "scenarios_on_route",
           "town_map", "town_name", "trigger_on_route", "write_routes"]
