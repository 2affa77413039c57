import dataclasses
import json

import pytest

from agent.config import CONFIGS, AgentConfig, get_config, register_config


def test_unknown_config_fails_loudly():
    with pytest.raises(KeyError, match="unknown agent config 'nope'"):
        get_config("nope")


def test_duplicate_config_name_fails():
    with pytest.raises(ValueError, match="twice"):
        register_config("paper")(lambda: CONFIGS["paper"])


def test_paper_config_has_the_paper_sizes():
    cfg = get_config("paper")
    assert (cfg.backbone, cfg.image_hw, cfg.pool_hw) == ("video_swin_t", (384, 704), (7, 7))
    assert (cfg.enc_layers, cfg.dec_layers, cfg.collision_queries) == (12, 6, 8)
    assert (cfg.focal_alpha, cfg.focal_gamma, cfg.waypoint_weight) == (0.95, 2.0, 0.1)
    assert (cfg.n_views, cfg.n_frames, cfg.n_waypoints) == (6, 3, 10)


def test_configs_are_frozen_and_overridable():
    cfg = get_config("cpu-small", enc_layers=3)
    assert cfg.enc_layers == 3 and CONFIGS["cpu-small"].enc_layers != 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.enc_layers = 4  # type: ignore[misc]


def test_json_round_trip(tmp_path):
    cfg = get_config("paper", pretrained_path="/x/swin.pt")
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(cfg.to_dict()))
    assert AgentConfig.from_file(path) == cfg
    with pytest.raises(ValueError, match="unknown"):
        AgentConfig.from_dict(cfg.to_dict() | {"bogus": 1})
