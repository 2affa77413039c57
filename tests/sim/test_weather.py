"""Weather: presets, validation, route keyframes, time of day, look() and apply_look()."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from sim.sensors.weather import (
    PRESETS,
    Weather,
    apply_look,
    interpolate,
    keyframes_from_xml,
    look,
    time_of_day,
    weather_at,
    weather_from_name,
)

ROUTES = Path("/work/shared/reference/leaderboard2/routes_devtest.xml")
NAMES = [f"{w}{t}" for t in ("Noon", "Sunset", "Night") for w in
         ("Clear", "Cloudy", "Wet", "WetCloudy", "SoftRain", "MidRain", "HardRain")]


def _carla_name(name: str) -> str:
    # CARLA spells the mid rain presets MidRainyNoon / MidRainSunset / MidRainyNight.
    return name.replace("MidRainNoon", "MidRainyNoon").replace("MidRainNight", "MidRainyNight")


@pytest.mark.parametrize("name", [_carla_name(n) for n in NAMES])
def test_presets_and_sun_altitude(name: str) -> None:
    w = weather_from_name(name)
    alt = w.sun_altitude_angle
    if name.endswith("Noon"):
        assert alt > 15 and time_of_day(w) == "day"
    elif name.endswith("Sunset"):
        assert 0 < alt <= 15 and time_of_day(w) == "sunset"
    else:
        assert alt < 0 and time_of_day(w) == "night"
    assert look(w).night == (alt < 0)


def test_preset_count_and_rain_order() -> None:
    assert len(PRESETS) == 21
    rains = [weather_from_name(n).precipitation for n in
             ("ClearNoon", "SoftRainNoon", "MidRainyNoon", "HardRainNoon")]
    assert rains == sorted(rains) and rains[0] == 0 and rains[-1] == 100


def test_bad_name_lists_choices() -> None:
    with pytest.raises(ValueError, match="ClearNoon") as e:
        weather_from_name("Sunny")
    assert "Sunny" in str(e.value) and "HardRainNight" in str(e.value)


@pytest.mark.parametrize(("field", "value"), [
    ("cloudiness", 101.0), ("precipitation", -1.0), ("sun_altitude_angle", 95.0),
    ("fog_density", 150.0), ("fog_distance", -1.0), ("wetness", math.nan), ("dust_storm", 200.0),
])
def test_out_of_range_rejected_naming_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        Weather(**{field: value})


def test_from_xml_attrs_devtest_routes() -> None:
    root = ET.parse(ROUTES).getroot()
    els = list(root.iter("weather"))
    assert els
    for el in els:
        w = Weather.from_xml_attrs(el.attrib)
        for key, raw in el.attrib.items():
            if key != "route_percentage":
                assert getattr(w, key) == pytest.approx(float(raw))
    first = Weather.from_xml_attrs(els[0].attrib)
    assert first.sun_altitude_angle == 90.0 and first.fog_density == 2.0
    frames = keyframes_from_xml(root.find("route"))
    assert [p for p, _ in frames] == [0.0, 100.0]
    mid = weather_at(frames, 50.0)
    assert mid.sun_altitude_angle == pytest.approx((90.0 + 15.0) / 2)
    assert weather_at(frames, 100.0).sun_altitude_angle == 15.0


def test_from_xml_attrs_errors() -> None:
    with pytest.raises(ValueError, match="humidity"):
        Weather.from_xml_attrs({"humidity": "3"})
    with pytest.raises(ValueError, match="cloudiness"):
        Weather.from_xml_attrs({"cloudiness": "lots"})
    # Missing attributes take leaderboard's base weather.
    assert Weather.from_xml_attrs({}).sun_altitude_angle == 70.0


def test_interpolate_ends_and_middle() -> None:
    a, b = weather_from_name("ClearNoon"), weather_from_name("HardRainNight")
    assert interpolate(a, b, 0.0) == a
    assert interpolate(a, b, 1.0) == b
    m = interpolate(a, b, 0.5)
    assert m.precipitation == pytest.approx(50.0)
    assert m.sun_altitude_angle == pytest.approx((45.0 - 90.0) / 2)


def test_look_night_darker_and_fog() -> None:
    noon, night = look(weather_from_name("ClearNoon")), look(weather_from_name("ClearNight"))
    assert night.ambient < 0.5 * noon.ambient
    assert sum(night.sky_top_rgb) < sum(noon.sky_top_rgb)
    foggy = look(Weather(fog_density=100.0))
    assert math.isfinite(foggy.fog_distance_m) and foggy.fog_distance_m < 100.0
    assert noon.fog_distance_m > 500.0
    assert math.isinf(look(Weather(fog_density=0.0)).fog_distance_m)
    sunset = look(weather_from_name("ClearSunset"))
    assert sunset.sun_tint_rgb[0] > sunset.sun_tint_rgb[2]  # warm: more red than blue
    wet = look(weather_from_name("WetNoon"))
    assert wet.road_darkening > noon.road_darkening and wet.road_specular > noon.road_specular
    rain = look(weather_from_name("HardRainNoon"))
    assert rain.rain_density == 1.0 and noon.rain_density == 0.0


def _scene(h: int = 96, w: int = 128) -> tuple[np.ndarray, np.ndarray]:
    rgb = np.full((h, w, 3), 60, np.uint8)
    depth = np.empty((h, w), np.float32)
    depth[:, : w // 2] = 3.0  # near half
    depth[:, w // 2:] = 150.0  # far half
    return rgb, depth


def test_apply_look_fog_far_closer_to_fog_colour() -> None:
    lk = look(Weather(fog_density=80.0, fog_distance=0.0))
    rgb, depth = _scene()
    out = apply_look(rgb, depth, lk, np.random.default_rng(0))
    fog = np.asarray(lk.fog_rgb)
    near = np.abs(out[:, :10].astype(float) - fog).mean()
    far = np.abs(out[:, -10:].astype(float) - fog).mean()
    assert far < near and far < 5.0


def test_apply_look_tints_once_and_leaves_light_to_the_rasteriser() -> None:
    """The post pass tints (sunset warm, night blue) but does not darken: the ambient light is
    the rasteriser's (night darkness is tested on rendered images in test_camera)."""
    rgb, _ = _scene()
    rgb[:] = 180
    noon = apply_look(rgb, None, look(weather_from_name("ClearNoon")))
    assert np.array_equal(noon, rgb)  # white tint, no fog without depth, no rain
    sunset = apply_look(rgb, None, look(weather_from_name("ClearSunset"))).astype(int)
    assert sunset[..., 0].mean() > sunset[..., 2].mean() + 20  # RGB: red above blue
    night = apply_look(rgb, None, look(weather_from_name("ClearNight"))).astype(int)
    assert night[..., 2].mean() > night[..., 0].mean()
    assert night.mean() > 0.8 * 180


def test_apply_look_rain_streaks_deterministic() -> None:
    lk = look(Weather(precipitation=100.0, fog_density=0.0))
    rgb, depth = _scene(384, 704)
    a = apply_look(rgb, depth, lk, np.random.default_rng(7))
    b = apply_look(rgb, depth, lk, np.random.default_rng(7))
    c = apply_look(rgb, depth, lk, np.random.default_rng(8))
    dry = apply_look(rgb, depth, look(Weather(fog_density=0.0)), np.random.default_rng(7))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert (a.astype(int) - dry.astype(int) > 20).sum() > 1000  # bright streak pixels


def test_apply_look_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="uint8"):
        apply_look(np.zeros((4, 4, 3), np.float32), None, look(Weather()))


def test_rain_streaks_add_white_at_35_percent_on_their_pixels_only() -> None:
    """A streak pixel becomes pixel + 0.35 * 255 (rounded, saturated), every other pixel keeps
    its value, and the input image is left as it was."""
    lk = look(Weather(precipitation=100.0, fog_density=0.0, sun_altitude_angle=45.0))
    rgb = np.random.default_rng(0).integers(0, 256, (96, 160, 3), np.uint8)
    before = rgb.copy()
    out = apply_look(rgb, None, lk, np.random.default_rng(3))
    assert np.array_equal(rgb, before) and out is not rgb
    changed = (out != rgb).any(-1)
    expect = np.minimum(rgb.astype(int) + round(0.35 * 255), 255)
    assert changed.sum() > 50
    assert np.array_equal(out[changed], expect[changed])
