"""One way to read configs (sim.fields.from_mapping / from_file): every config of the project
goes through JSON and comes back the same object; a bad key, type or file is refused with a
ValueError naming where it sits, the value and what is allowed."""

from __future__ import annotations

import dataclasses
import json

import pytest

from agent.config import CONFIGS, AgentConfig
from agent.driver import DriverConfig
from agent.light import LightConfig
from agent.train import TrainConfig
from dataset.config import GenerateConfig
from expert.config import ExpertConfig
from scenarios.criteria import CriteriaConfig
from sim.config import WorldConfig
from sim.corridor import CorridorConfig
from sim.fields import from_file, from_mapping
from sim.sensors.weather import PRESETS, Weather
from sim.traffic import TrafficConfig


@dataclasses.dataclass(frozen=True)
class Inner:
    x: int
    y: float = 0.5


@dataclasses.dataclass(frozen=True)
class Outer:
    inner: Inner | None = None
    pairs: tuple[tuple[int, int], ...] = ()
    inners: tuple[Inner, ...] = ()


CONFIG_VALUES = [
    WorldConfig(),
    WorldConfig(map="highway", vehicles_count=3, weather=PRESETS["WetSunset"],
                traffic=TrafficConfig(speed_factor=(0.5, 0.9)),
                corridor=CorridorConfig(enabled=False)),
    *(WorldConfig(weather=w) for w in PRESETS.values()),
    GenerateConfig(),
    GenerateConfig(resolution=(448, 256), cameras=("CAM_FRONT",), driver="agent", beta=0.5),
    *CONFIGS.values(),
    LightConfig(),
    DriverConfig(),
    ExpertConfig(),
    CriteriaConfig(),
    CriteriaConfig(route_timeout_override_s=300.0, infractions=False),
    TrainConfig(),
    Outer(Inner(1), ((1, 2), (3, 4)), (Inner(2, 1.5), Inner(3))),
]


@pytest.mark.parametrize("cfg", CONFIG_VALUES, ids=lambda c: type(c).__name__)
def test_every_config_comes_back_from_json_as_the_same_object(cfg):
    data = json.loads(json.dumps(dataclasses.asdict(cfg)))
    back = from_mapping(type(cfg), data)
    assert back == cfg and repr(back) == repr(cfg)  # repr: int stays int, float float


def test_the_thin_readers_are_from_mapping():
    w = WorldConfig(weather=Weather(sun_altitude_angle=10.0))
    assert WorldConfig.from_dict(json.loads(json.dumps(dataclasses.asdict(w)))) == w
    agent = CONFIGS["paper"]
    assert AgentConfig.from_dict(json.loads(json.dumps(agent.to_dict()))) == agent
    assert GenerateConfig.from_dict({"resolution": [448, 256]}).resolution == (448, 256)


def test_a_subset_keeps_the_defaults_and_none_is_taken_for_an_optional_config():
    assert from_mapping(ExpertConfig, {"ahead": {"brake_m": 2.0}}) == ExpertConfig(
        ahead=dataclasses.replace(ExpertConfig().ahead, brake_m=2.0))
    assert from_mapping(Outer, {"inner": None}) == Outer()


@pytest.mark.parametrize(("cls", "data", "words"), [
    (WorldConfig, {"vehicles": 3}, ["WorldConfig: unknown key 'vehicles'", "(value 3)",
                                    "'vehicles_count'"]),
    (WorldConfig, {"traffic": {"vehicles": 3}}, ["unknown key 'traffic.vehicles'", "(value 3)",
                                                 "'speed_factor'"]),
    (WorldConfig, {"weather": {"fog": 1.0}}, ["unknown key 'weather.fog'", "'fog_density'"]),
    (ExpertConfig, {"ahead": {"brak_m": 1}}, ["unknown key 'ahead.brak_m'", "'brake_m'"]),
    (Outer, {"inners": [{"x": 1}, {"z": 2}]}, ["unknown key 'inners[1].z'", "(value 2)"]),
])
def test_an_unknown_key_is_named_with_its_dotted_path(cls, data, words):
    with pytest.raises(ValueError) as e:
        from_mapping(cls, data)
    for w in words:
        assert w in str(e.value)


@pytest.mark.parametrize(("cls", "data", "message"), [
    (WorldConfig, {"vehicles_count": "3"}, "WorldConfig: vehicles_count = '3' must be int"),
    (WorldConfig, {"ego": {"length_m": "long"}},
     "EgoConfig: ego.length_m = 'long' must be float"),
    (WorldConfig, {"traffic": {"speed_factor": [1, "a"]}},
     "TrafficConfig: traffic.speed_factor = (1, 'a') must be tuple[float, float]"),
    (WorldConfig, {"traffic": 3}, "WorldConfig: traffic = 3 must be TrafficConfig"),
    (WorldConfig, {"weather": 3}, "WorldConfig: weather = 3 must be str | "),
    (CriteriaConfig, {"infractions": "no"}, "CriteriaConfig: infractions = 'no' must be bool"),
    (CriteriaConfig, {"route_timeout_override_s": "300"},
     "CriteriaConfig: route_timeout_override_s = '300' must be float | None"),
    (TrainConfig, {"lr": True}, "TrainConfig: lr = True must be float"),
    (LightConfig, {"top_rows": "x"}, "LightConfig: top_rows = 'x' must be int"),
    (LightConfig, {"widths": [16, 2.5]},
     "LightConfig: widths = (16, 2.5) must be tuple[int, ...]"),
    (ExpertConfig, {"lon": {"kp": 1.0, "ki": 0.0, "kd": 0.0, "buffer": 2.0}},
     "PIDGains: lon.buffer = 2.0 must be int"),
    (DriverConfig, {"creep": 1}, "DriverConfig: creep = 1 must be bool"),
])
def test_a_wrong_type_names_the_class_the_field_the_value_and_the_type(cls, data, message):
    with pytest.raises(ValueError) as e:
        from_mapping(cls, data)
    assert message in str(e.value)


@pytest.mark.parametrize(("cls", "data", "message"), [
    (ExpertConfig, {"lon": {"kp": 1.0}}, "PIDGains: missing keys ['lon.ki', 'lon.kd', "
                                         "'lon.buffer']"),
    (AgentConfig, {"backbone": "resnet18"}, "AgentConfig: missing keys ['image_hw'"),
    (WorldConfig, {"weather": {"fog_density": 500.0}},
     "weather: Weather: fog_density=500.0 out of range"),
    (WorldConfig, {"vehicles_count": -2}, "'vehicles_count' = -2 must be an integer >= 0"),
    (LightConfig, {"top_rows": 4}, "LightConfig: top_rows 4 must be >= 8"),
    (DriverConfig, {"every_ticks": 3}, "every_ticks 3 must divide"),
    (DriverConfig, {"emergency": {"every_ticks": 0}}, "every_ticks 0 must be >= 1"),
    (DriverConfig, {"emergency": {"decel_mps2": 0.0}},
     "EmergencyConfig: decel_mps2 0.0 must be > 0"),
    (GenerateConfig, {"beta": 2.0}, "beta 2.0 must be in [0, 1]"),
    (TrainConfig, [1, 2], "TrainConfig: config = [1, 2] must be a JSON object"),
])
def test_missing_keys_and_the_configs_own_range_checks_are_value_errors(cls, data, message):
    with pytest.raises(ValueError) as e:
        from_mapping(cls, data)
    assert message in str(e.value)


def test_where_prefixes_every_message():
    for data in ({"nope": 1}, {"merge_s": "5"}, {"min_speed_checkpoints": 4.5}):
        with pytest.raises(ValueError, match=r"^routes/a\.json: CriteriaConfig: "):
            from_mapping(CriteriaConfig, data, where="routes/a.json")


@pytest.mark.parametrize("cls", [ExpertConfig, CriteriaConfig, TrainConfig])
def test_expert_criteria_and_train_configs_load_from_a_file(tmp_path, cls):
    cfg = {ExpertConfig: ExpertConfig(fps=10, ahead=dataclasses.replace(
               ExpertConfig().ahead, follow_m=12.0)),
           CriteriaConfig: CriteriaConfig(blocked_s=90.0, route_timeout_override_s=20.0),
           TrainConfig: TrainConfig(epochs=3, lr=3e-4)}[cls]
    path = tmp_path / "c.json"
    path.write_text(json.dumps(dataclasses.asdict(cfg)))
    assert from_file(cls, path) == cfg and from_file(cls, path) != cls()


@pytest.mark.parametrize(("text", "words"), [
    (None, ["No such file"]),
    ("{\"epochs\": ", ["Expecting value"]),
    ("[1, 2]", ["must hold a JSON object, not [1, 2]"]),
    ("{\"epochs\": \"3\"}", ["TrainConfig: epochs = '3' must be int"]),
    ("{\"epoch\": 3}", ["TrainConfig: unknown key 'epoch' (value 3)"]),
])
def test_a_file_error_names_the_file(tmp_path, text, words):
    path = tmp_path / "train.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError) as e:
        from_file(TrainConfig, path)
    assert str(e.value).startswith(f"{path}: ")
    for w in words:
        assert w in str(e.value)
