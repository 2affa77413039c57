"""Sensors: pure functions of a world snapshot (`Scene`) and a sensor spec.

Cameras: `CameraSpec` / `rig()` / `DEFAULT_RIG` (sim.sensors.camera), `Scene.from_world`
(sim.sensors.scene), `render_camera(scene, spec, look) -> CameraImage` with `Look` for lighting
and weather (sim.sensors.raster), `SemanticClass` / `colorize` (sim.sensors.semantic).
"""

from sim.sensors.camera import DEFAULT_RIG, CameraSpec, rig
from sim.sensors.raster import CameraImage, Look, render_camera, render_rig
from sim.sensors.scene import Scene
from sim.sensors.semantic import PALETTE_RGB, SemanticClass, colorize

__all__ = [
    "DEFAULT_RIG", "PALETTE_RGB", "CameraImage", "CameraSpec", "Look", "Scene", "SemanticClass",
    "colorize", "render_camera", "render_rig", "rig",
]
