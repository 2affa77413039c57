"""World configuration: a frozen dataclass with validated fields, built from plain dicts."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sim.corridor import CorridorConfig
from sim.ego import EgoConfig
from sim.fields import from_mapping
from sim.maps import map_params
from sim.sensors.weather import Weather, weather_from_name
from sim.traffic import TrafficConfig

DT = 1.0 / 20.0  # the fixed simulation step (s)


@dataclass(frozen=True)
class WorldConfig:
    """What world to simulate.

    map / map_seed / map_params: which map builder, its seed and parameter overrides.
    vehicles_count / pedestrians_count: background actors held within `traffic_radius_m` of
    the ego (spawned at least `spawn_min_dist_m` away once the episode runs).
    corridor: in an episode reset with a route (`World.reset(route=...)`), where along it the
    background vehicles are spawned and kept (sim.corridor: the leaderboard's Background
    Activity populates the ego's route only); without a route, or disabled, anywhere within
    the radius.
    weather: the CARLA weather preset name (sim.sensors.weather.PRESETS) or a `Weather` value
    that sets weather and time of day for the episode's sensors (`resolve_weather`); a runner
    may change `World.weather` during the episode (a route's weather keyframes).
    """

    map: str = "urban"
    map_seed: int = 0
    map_params: dict = field(default_factory=dict)
    vehicles_count: int = 40
    pedestrians_count: int = 20
    traffic_radius_m: float = 160.0
    spawn_min_dist_m: float = 40.0
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    ego: EgoConfig = field(default_factory=EgoConfig)
    corridor: CorridorConfig = field(default_factory=CorridorConfig)
    weather: str | Weather = "ClearNoon"

    def __post_init__(self):
        for key in ("vehicles_count", "pedestrians_count"):
            v = getattr(self, key)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"config: {key!r} = {v!r} must be an integer >= 0")
        for key in ("traffic_radius_m", "spawn_min_dist_m"):
            v = getattr(self, key)
            if not isinstance(v, int | float) or v < 0:
                raise ValueError(f"config: {key!r} = {v!r} must be a number >= 0")
        map_params(self.map, self.map_params)  # rejects unknown maps and bad map parameters
        if isinstance(self.weather, Weather):
            return
        if not isinstance(self.weather, str):
            raise ValueError(f"config: 'weather' = {self.weather!r} must be a preset name or a "
                             "Weather")
        try:
            weather_from_name(self.weather)
        except ValueError as e:
            raise ValueError(f"config: 'weather': {e}") from None

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WorldConfig:
        """Build from a dict as `dataclasses.asdict` writes it, through JSON or not (any subset
        of the fields): nested `traffic` / `ego` / `corridor` dicts override those configs, a
        `weather` dict gives a `Weather` by field names. Unknown keys and wrong types raise
        ValueError naming them (sim.fields.from_mapping)."""
        return from_mapping(cls, d)


def resolve_weather(weather: str | Weather) -> Weather:
    """A config's `weather` as a `Weather`: a preset looked up by name, a `Weather` as is."""
    return weather if isinstance(weather, Weather) else weather_from_name(weather)
