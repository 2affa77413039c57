"""Weather and time of day: CARLA's weather parameters, its presets, and how they look.

`Weather` carries carla.WeatherParameters' fields with CARLA's names and ranges; `PRESETS` holds
the CARLA preset names with values close to CARLA 0.9.15's (WeatherParameters.cpp). Route files
give weather keyframes at route percentages (`Weather.from_xml_attrs`, `keyframes_from_xml`,
`weather_at`). `look(weather)` turns a weather into the one set of rendering parameters (`Look`,
RGB colours): the rasteriser uses the light (ambient, sky colours, road darkening and specular,
lit lamps and headlights at night); `apply_look` is the post pass that applies tint, fog and
rain streaks, once, to an image already rendered (`sim.sensors.raster.render_camera` calls it).
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields, replace

import cv2
import numpy as np

_INF = math.inf
# name: (lowest, highest) allowed, inclusive. sun_azimuth_angle allows CARLA presets' -1.
# Leaderboard 2.0's base weather for <weather> elements: their attributes override it.
XML_BASE: dict[str, float] = {"sun_altitude_angle": 70.0, "cloudiness": 50.0}
RANGES: dict[str, tuple[float, float]] = {
    "cloudiness": (0.0, 100.0),
    "precipitation": (0.0, 100.0),
    "precipitation_deposits": (0.0, 100.0),
    "wind_intensity": (0.0, 100.0),
    "sun_azimuth_angle": (-360.0, 360.0),
    "sun_altitude_angle": (-90.0, 90.0),
    "fog_density": (0.0, 100.0),
    "fog_distance": (0.0, _INF),
    "fog_falloff": (0.0, _INF),
    "wetness": (0.0, 100.0),
    "scattering_intensity": (0.0, _INF),
    "mie_scattering_scale": (0.0, _INF),
    "rayleigh_scattering_scale": (0.0, _INF),
    "dust_storm": (0.0, 100.0),
}


@dataclass(frozen=True)
class Weather:
    """carla.WeatherParameters. Percentages 0..100 unless said; angles in degrees.

    cloudiness, precipitation (rain), precipitation_deposits (puddles), wind_intensity,
    sun_azimuth_angle (0..360; CARLA presets use -1 for "the map's default"),
    sun_altitude_angle (-90..90, 0 the horizon), fog_density (0..100), fog_distance (m, where
    fog starts), fog_falloff (>= 0, fog density falloff with height), wetness,
    scattering_intensity, mie_scattering_scale, rayleigh_scattering_scale (>= 0), dust_storm.
    Defaults are CARLA's ClearNoon.
    """

    cloudiness: float = 5.0
    precipitation: float = 0.0
    precipitation_deposits: float = 0.0
    wind_intensity: float = 10.0
    sun_azimuth_angle: float = -1.0
    sun_altitude_angle: float = 45.0
    fog_density: float = 2.0
    fog_distance: float = 0.75
    fog_falloff: float = 0.1
    wetness: float = 0.0
    scattering_intensity: float = 1.0
    mie_scattering_scale: float = 0.03
    rayleigh_scattering_scale: float = 0.0331
    dust_storm: float = 0.0

    def __post_init__(self) -> None:
        for name, (lo, hi) in RANGES.items():
            v = getattr(self, name)
            if isinstance(v, bool | str) or not isinstance(v, int | float | np.number) \
                    or math.isnan(v):
                raise ValueError(f"Weather: {name}={v!r} must be a number in [{lo}, {hi}]")
            if not lo <= v <= hi:
                raise ValueError(f"Weather: {name}={v!r} out of range [{lo}, {hi}]")

    @classmethod
    def from_xml_attrs(cls, attrs: dict[str, str]) -> Weather:
        """A weather from a route file's <weather> element attributes (strings).

        Like leaderboard 2.0's route parser: start from `Weather(sun_altitude_angle=70,
        cloudiness=50)`, override every attribute given; `route_percentage` is skipped (see
        `keyframes_from_xml`). An unknown attribute or a bad number raises ValueError naming it.
        """
        names = {f.name for f in fields(cls)}
        values: dict[str, float] = dict(XML_BASE)
        for key, raw in attrs.items():
            if key == "route_percentage":
                continue
            if key not in names:
                raise ValueError(f"<weather> attribute {key!r} is not a weather parameter; "
                                 f"known: {', '.join(sorted(names))}")
            try:
                values[key] = float(raw)
            except ValueError:
                raise ValueError(f"<weather> attribute {key}={raw!r} is not a number") from None
        return cls(**values)


def interpolate(w0: Weather, w1: Weather, t: float) -> Weather:
    """Field-wise linear blend: `w0` at t = 0, `w1` at t = 1 (t clamped to [0, 1])."""
    t = min(max(float(t), 0.0), 1.0)
    if t == 0.0:
        return w0
    if t == 1.0:
        return w1
    def blend(a: float, b: float) -> float:  # never outside [a, b] by rounding
        return min(max(a + t * (b - a), min(a, b)), max(a, b))

    return Weather(**{f.name: blend(getattr(w0, f.name), getattr(w1, f.name))
                      for f in fields(Weather)})


def keyframes_from_xml(route: ET.Element) -> list[tuple[float, Weather]]:
    """(route_percentage, Weather) keyframes of a <route> element's <weathers>, sorted by
    percentage; a route without <weather> elements gets leaderboard's base weather at 0 %."""
    frames = [(float(el.attrib.get("route_percentage", 0.0)), Weather.from_xml_attrs(el.attrib))
              for el in route.iter("weather")]
    if not frames:
        frames = [(0.0, Weather(**XML_BASE))]
    return sorted(frames, key=lambda f: f[0])


def weather_at(keyframes: list[tuple[float, Weather]], percentage: float) -> Weather:
    """Weather at `percentage` (0..100) of the route: linear between the keyframes around it,
    the first / last keyframe before / after them (as leaderboard's RouteWeatherBehavior)."""
    if not keyframes:
        raise ValueError("weather_at: no keyframes")
    if percentage <= keyframes[0][0]:
        return keyframes[0][1]
    for (p0, w0), (p1, w1) in itertools.pairwise(keyframes):
        if percentage <= p1:
            return interpolate(w0, w1, (percentage - p0) / (p1 - p0) if p1 > p0 else 1.0)
    return keyframes[-1][1]


def time_of_day(weather: Weather) -> str:
    """"night" below 0 deg of sun altitude, "sunset" from 0 to 15 deg, "day" above."""
    alt = weather.sun_altitude_angle
    if alt < 0.0:
        return "night"
    return "sunset" if alt <= 15.0 else "day"


# ---- presets (CARLA 0.9.15 values; fog_distance / fog_falloff / scattering kept as CARLA's) ----
def _p(cloud: float, rain: float, dep: float, wind: float, alt: float, fog: float, fog_d: float,
       fog_f: float, wet: float) -> Weather:
    return Weather(cloudiness=cloud, precipitation=rain, precipitation_deposits=dep,
                   wind_intensity=wind, sun_azimuth_angle=-1.0, sun_altitude_angle=alt,
                   fog_density=fog, fog_distance=fog_d, fog_falloff=fog_f, wetness=wet)


PRESETS: dict[str, Weather] = {
    "ClearNoon": _p(5, 0, 0, 10, 45, 2, 0.75, 0.1, 0),
    "CloudyNoon": _p(60, 0, 0, 10, 45, 3, 0.75, 0.1, 0),
    "WetNoon": _p(5, 0, 50, 10, 45, 3, 0.75, 0.1, 0),
    "WetCloudyNoon": _p(60, 0, 50, 10, 45, 3, 0.75, 0.1, 0),
    "SoftRainNoon": _p(20, 30, 50, 30, 45, 3, 0.75, 0.1, 0),
    "MidRainyNoon": _p(60, 60, 60, 60, 45, 3, 0.75, 0.1, 0),
    "HardRainNoon": _p(100, 100, 90, 100, 45, 7, 0.75, 0.1, 0),
    "ClearSunset": _p(5, 0, 0, 10, 15, 2, 0.75, 0.1, 0),
    "CloudySunset": _p(60, 0, 0, 10, 15, 3, 0.75, 0.1, 0),
    "WetSunset": _p(5, 0, 50, 10, 15, 2, 0.75, 0.1, 0),
    "WetCloudySunset": _p(60, 0, 50, 10, 15, 2, 0.75, 0.1, 0),
    "SoftRainSunset": _p(20, 30, 50, 30, 15, 2, 0.75, 0.1, 0),
    "MidRainSunset": _p(60, 60, 60, 60, 15, 3, 0.75, 0.1, 0),
    "HardRainSunset": _p(100, 100, 90, 100, 15, 7, 0.75, 0.1, 0),
    "ClearNight": _p(5, 0, 0, 10, -90, 60, 75, 1.0, 0),
    "CloudyNight": _p(60, 0, 0, 10, -90, 60, 0.75, 0.1, 0),
    "WetNight": _p(5, 0, 50, 10, -90, 60, 75, 1.0, 60),
    "WetCloudyNight": _p(60, 0, 50, 10, -90, 60, 0.75, 0.1, 60),
    "SoftRainNight": _p(60, 30, 50, 30, -90, 60, 0.75, 0.1, 60),
    "MidRainyNight": _p(80, 60, 60, 60, -90, 60, 0.75, 0.1, 80),
    "HardRainNight": _p(100, 100, 90, 100, -90, 100, 0.75, 0.1, 100),
}


def weather_from_name(name: str) -> Weather:
    """The preset called `name` (CARLA's spelling); ValueError listing the valid names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown weather preset {name!r}; valid: {', '.join(PRESETS)}"
                         ) from None


# ---- how a weather looks ----------------------------------------------------------------------
FOG_EXTINCTION_PER_M = 0.04  # at fog_density 100
RAIN_EXTINCTION_PER_M = 0.008  # at precipitation 100
RAIN_STREAKS_PER_MPX = 1500.0  # at precipitation 100, per million pixels
SKY_DISTANCE_M = 1000.0  # how far fog takes the sky (and anything farther) to be
# Dry weather with at most this fog_density (CARLA's clear / cloudy / wet presets' 2..3) is a
# light haze that the rasteriser's horizon haze already draws: no fog post pass (it would cost
# a depth pass and a blend per camera for a few grey levels).
HAZE_FOG_DENSITY = 3.0
RAIN_STREAK_ADD = 89  # round(0.35 * 255): a rain streak adds white at 35 %

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Look:
    """How a weather looks: the one set of rendering parameters (RGB colours 0..255, like the
    camera images; multipliers around 1). `look(weather)` makes one.

    Used by the rasteriser (sim.sensors.raster): ambient (light factor 0..1, 1 a clear noon;
    multiplies every non-emissive colour), sky_top_rgb / sky_bottom_rgb (the sky gradient at the
    image top / the horizon), road_darkening (0..1: the ground colour times 1 - it),
    road_specular (0..1: how much the road mirrors the horizon sky, more at grazing angles),
    night (lamps, traffic lights and headlights lit; ground lit by the ego's headlight beams).
    Used by `apply_look` (the post pass): sun_tint_rgb (per-channel multipliers: warm at
    sunset, blue at night); fog_rgb, fog_distance_m (e-folding distance of fog transmittance,
    m; inf: no fog), fog_start_m (fog begins there, m), fog_strength (the most a far pixel is
    fogged, 0..1); rain_density (0..1), rain_streaks_per_mpx (streaks per million pixels),
    rain_length_frac (streak length, fraction of the image height), rain_angle_deg (slant from
    vertical, deg: wind). Context: visibility_m (3 x fog_distance_m, 5 % contrast left, m),
    time_of_day ("day" | "sunset" | "night").
    """

    ambient: float
    sun_tint_rgb: RGB
    sky_top_rgb: RGB
    sky_bottom_rgb: RGB
    fog_rgb: RGB
    fog_distance_m: float
    fog_start_m: float
    fog_strength: float
    visibility_m: float
    rain_density: float
    rain_streaks_per_mpx: float
    rain_length_frac: float
    rain_angle_deg: float
    road_darkening: float
    road_specular: float
    night: bool
    time_of_day: str


def _mix(a: RGB, b: RGB, t: float) -> RGB:
    return tuple(float((1 - t) * x + t * y) for x, y in zip(a, b, strict=True))  # type: ignore


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


def look(weather: Weather) -> Look:
    """Rendering parameters of `weather`. The formulas (alt = sun altitude deg, c = cloudiness,
    p = precipitation, f = fog_density, all 0..1 but alt):

    - sun = smoothstep((alt + 5) / 25); ambient = 0.18 + 0.82 sun (1 - 0.45 c)(1 - 0.2 p),
      so night sits at 0.18 and a clear noon near 1.
    - warmth = smoothstep((25 - alt) / 20) when alt > -4 (dimmed by clouds): the tint goes
      from white to (1.15, 0.88, 0.72) RGB; at night (alt < 0) towards moonlight
      (0.85, 0.97, 1.1).
    - fog extinction k = 0.04 f + 0.008 p per m; fog_distance_m = 1 / k (inf if k = 0, or if
      dry with fog_density <= HAZE_FOG_DENSITY: haze only), visibility 3 / k;
      fog_strength = min(0.3 + 1.5 f + 0.3 p, 1): full fog when dense.
    - fog colour: halfway between the sky's bottom colour and grey 200, times
      (0.1 + 0.9 ambient), so night fog is dark.
    - rain: 1500 p streaks per Mpx, length (0.03 + 0.05 p) x height, slant 30 x wind deg.
    - road_darkening = 0.35 max(wetness, deposits, 0.6 p); road_specular = min(0.7 deposits +
      0.3 wetness + 0.2 p, 1).
    """
    w = weather
    alt = w.sun_altitude_angle
    c, p, f = w.cloudiness / 100, w.precipitation / 100, w.fog_density / 100
    sun = _smooth((alt + 5.0) / 25.0)
    ambient = 0.18 + 0.82 * sun * (1 - 0.45 * c) * (1 - 0.2 * p)
    warmth = _smooth((25.0 - alt) / 20.0) * (1 - 0.6 * c) if alt > -4 else 0.0
    tint = _mix((1.0, 1.0, 1.0), (1.15, 0.88, 0.72), warmth)
    moon = _smooth(-alt / 6.0)
    tint = _mix(tint, (0.85, 0.97, 1.1), moon)

    clear_top, clear_bot = (95.0, 165.0, 225.0), (185.0, 215.0, 245.0)
    grey_top, grey_bot = (168.0, 172.0, 175.0), (198.0, 202.0, 205.0)
    dusk_top, dusk_bot = (85.0, 110.0, 160.0), (245.0, 155.0, 95.0)
    night_top, night_bot = (8.0, 18.0, 35.0), (28.0, 40.0, 60.0)
    top = _mix(_mix(clear_top, dusk_top, warmth), grey_top, c * 0.85)
    bot = _mix(_mix(clear_bot, dusk_bot, warmth), grey_bot, c * 0.85)
    top = _mix(top, night_top, moon)
    bot = _mix(bot, night_bot, moon)
    # Rain and clouds dim the sky with the ambient light.
    dim = 1.0 - 0.35 * p
    top = tuple(v * dim for v in top)
    bot = tuple(v * dim for v in bot)

    k = FOG_EXTINCTION_PER_M * f + RAIN_EXTINCTION_PER_M * p
    haze_only = w.fog_density <= HAZE_FOG_DENSITY and p == 0.0
    fog_d = 1.0 / k if k > 0 and not haze_only else _INF
    fog_col = _mix(bot, (200.0, 200.0, 200.0), 0.5)
    fog_col = tuple(min(v * (0.1 + 0.9 * ambient), 255.0) for v in fog_col)
    wet = max(w.wetness, w.precipitation_deposits, 60.0 * p) / 100
    return Look(
        ambient=float(ambient), sun_tint_rgb=tint, sky_top_rgb=top,  # type: ignore[arg-type]
        sky_bottom_rgb=bot, fog_rgb=fog_col,  # type: ignore[arg-type]
        fog_distance_m=fog_d, fog_start_m=float(w.fog_distance),
        fog_strength=min(0.3 + 1.5 * f + 0.3 * p, 1.0), visibility_m=3.0 * fog_d,
        rain_density=p, rain_streaks_per_mpx=RAIN_STREAKS_PER_MPX * p,
        rain_length_frac=0.03 + 0.05 * p, rain_angle_deg=30.0 * w.wind_intensity / 100,
        road_darkening=0.35 * wet,
        road_specular=min(0.7 * w.precipitation_deposits / 100 + 0.3 * w.wetness / 100
                          + 0.2 * p, 1.0),
        night=alt < 0.0, time_of_day=time_of_day(w))


def _fog_rows(fog_w: np.ndarray) -> tuple[int, int]:
    """The rows [r0, r1) of the fog weights (H, W) that hold fog: the others (weight 0, nearer
    than fog_start_m) blend to themselves. Fog in the first and the last row (the sky, the
    near ground: fog starting near the camera) gives every row without a search."""
    if fog_w[0].max() > 0 and fog_w[-1].max() > 0:
        return 0, len(fog_w)
    rows = np.flatnonzero((fog_w > 0).any(1))
    return int(rows[0]), int(rows[-1]) + 1


def has_fog(lk: Look) -> bool:
    """Whether `apply_look` fogs images of `lk` (given their depth or fog weights)."""
    return math.isfinite(lk.fog_distance_m) and lk.fog_strength > 0


def fog_weight(depth: np.ndarray, lk: Look) -> np.ndarray:
    """The fog weights float32 (0 .. fog_strength, the shape of depth) of depths m: fog_strength
    (1 - exp(-x / fog_distance_m)), x = max(min(depth, SKY_DISTANCE_M) - fog_start_m, 0) (the
    sky counts as 1 km away). Elementwise, so the weight of a depth does not depend on the
    array it is in (the rasteriser paints faces' weights)."""
    x = np.subtract(depth, np.float32(lk.fog_start_m), dtype=np.float32)
    np.clip(x, 0.0, np.float32(max(SKY_DISTANCE_M - lk.fog_start_m, 0.0)), out=x)
    x *= np.float32(-1.0 / lk.fog_distance_m)
    if x.size == 0:
        return x
    fog_w = cv2.exp(np.atleast_2d(x)).reshape(x.shape)
    fog_w *= np.float32(-lk.fog_strength)
    fog_w += np.float32(lk.fog_strength)  # strength * (1 - exp(-x))
    return fog_w


def apply_look(rgb: np.ndarray, depth: np.ndarray | None, lk: Look,
               rng: np.random.Generator | None = None, *,
               fog_w: np.ndarray | None = None) -> np.ndarray:
    """The post pass of `lk` on a rendered image (the rasteriser already applied the light:
    ambient, sky, road, lamps); returns the (H, W, 3) uint8 RGB result (`rgb` itself when
    nothing applies, a new array otherwise).

    rgb (H, W, 3) uint8 RGB; depth (H, W) float m along the view (the sky SKY_DISTANCE_M or
    more; None: no fog, unless fog_w (H, W) float32 gives the fog weights (`fog_weight`) in
    its place). In order, each once:
    - tint: sun_tint_rgb per channel, via a lookup table (skipped when white);
    - fog: pixel = lerp(pixel, fog colour, fog_strength (1 - exp(-x / fog_distance_m))),
      x = max(min(depth, SKY_DISTANCE_M) - fog_start_m, 0) (the sky counts as 1 km away;
      rows without fog are left as they are);
    - rain: thin light streaks drawn in one cv2.polylines batch at positions drawn from `rng`
      (deterministic for a seeded generator; default seed 0), added at 35 % (RAIN_STREAK_ADD).
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"apply_look: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    h, w = rgb.shape[:2]
    out = rgb
    if any(abs(m - 1.0) > 1e-3 for m in lk.sun_tint_rgb):
        mult = np.asarray(lk.sun_tint_rgb, np.float32)
        lut = np.clip(np.arange(256, dtype=np.float32)[:, None] * mult[None], 0, 255)
        out = cv2.LUT(rgb, lut.astype(np.uint8).reshape(1, 256, 3))

    if (depth is not None or fog_w is not None) and has_fog(lk):
        given = depth if fog_w is None else fog_w
        if given.shape != (h, w):
            raise ValueError(f"apply_look: depth / fog weights shape {given.shape} != image "
                             f"{(h, w)}")
        fog_w = fog_weight(depth, lk) if fog_w is None else fog_w
        if float(fog_w.max()) > 0.5 / 255:
            r0, r1 = _fog_rows(fog_w)
            fog_row = np.tile(np.asarray(lk.fog_rgb, np.float32).round().astype(np.uint8), w)
            fog_img = np.broadcast_to(fog_row, (r1 - r0, 3 * w)).reshape(r1 - r0, w, 3)
            out = out.copy() if out is rgb else out
            fw = fog_w[r0:r1]
            cv2.blendLinear(out[r0:r1], fog_img, 1 - fw, fw, dst=out[r0:r1])

    n = round(lk.rain_streaks_per_mpx * h * w / 1e6)
    if n > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        length = lk.rain_length_frac * h * (0.6 + 0.8 * rng.random(n))
        ang = math.radians(lk.rain_angle_deg)
        x0 = rng.random(n) * (w + h * math.tan(ang)) - h * math.tan(ang) * 0.5
        y0 = rng.random(n) * h
        x1 = x0 + length * math.sin(ang)
        y1 = y0 + length * math.cos(ang)
        segs = np.stack([np.stack([x0, y0], 1), np.stack([x1, y1], 1)], 1).round()
        mask = np.zeros((h, w), np.uint8)
        cv2.polylines(mask, list(segs.astype(np.int32)), False, 255, 1, cv2.LINE_8)
        # on the streak pixels only: pixel + RAIN_STREAK_ADD (white at 35 %), saturated
        out = out.copy() if out is rgb else out
        cv2.add(out, (RAIN_STREAK_ADD,) * 3, dst=out, mask=mask)
    return out


DEFAULT_LOOK: Look = look(PRESETS["ClearNoon"])


def with_fields(weather: Weather, **changes: float) -> Weather:
    """A copy of `weather` with some fields changed (validated)."""
    return replace(weather, **changes)


__all__ = ["DEFAULT_LOOK", "PRESETS", "RANGES", "Look", "Weather", "apply_look", "fog_weight",
           "has_fog", "interpolate", "keyframes_from_xml", "look", "time_of_day", "weather_at",
           "weather_from_name", "with_fields"]
