"""Sensors: pure functions of a world snapshot (`Scene`) and a sensor spec.

Cameras: `CameraSpec` / `rig()` / `DEFAULT_RIG` (sim.sensors.camera), `Scene.from_world`
(sim.sensors.scene), `render_camera(scene, spec, look) -> CameraImage` and
`render_rig(scene, specs, weather, rng)` (sim.sensors.raster; keyword options:
`RenderOptions`), `SemanticClass` / `colorize` (sim.sensors.semantic). Weather and time of
day: `Weather`, `PRESETS`, `weather_from_name` and `look(weather) -> Look`, the one set of
rendering parameters (sim.sensors.weather).
"""

from sim.sensors.camera import DEFAULT_RIG, CameraSpec, rig
from sim.sensors.raster import CameraImage, RenderOptions, render_camera, render_rig
from sim.sensors.scene import Scene
from sim.sensors.semantic import PALETTE_RGB, SemanticClass, colorize
from sim.sensors.weather import PRESETS, Look, Weather, look, weather_from_name

__all__ = [
    "DEFAULT_RIG", "PALETTE_RGB", "PRESETS", "CameraImage", "CameraSpec", "Look",
    "RenderOptions", "Scene", "SemanticClass", "Weather", "colorize", "look", "render_camera",
    "render_rig", "rig", "weather_from_name",
]
