import json

import pytest
import torch
from torch.utils.data import DataLoader

from agent.checkpoint import CONFIG_FILE, MODEL_FILE, load_model
from agent.config import AgentConfig
from agent.eval_open import evaluate
from agent.model import DriveCoTAgent
from agent.train import TrainConfig, _config, train
from tests.agent.helpers import SyntheticDataset, tiny_config


def _rows(run):
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


def test_train_saves_plain_checkpoints_logs_metrics_and_resumes(tmp_path):
    cfg, data, run = tiny_config(), SyntheticDataset(8), tmp_path / "run"
    tcfg = TrainConfig(epochs=2, batch_size=4, lr=3e-3, workers=0, log_every=1)
    logged: list[str] = []
    model = train(cfg, tcfg, data, run, val_set=SyntheticDataset(4, seed=9), log=logged.append)
    assert AgentConfig.from_file(run / CONFIG_FILE) == cfg
    state = torch.load(run / MODEL_FILE, weights_only=True)
    assert set(state) == set(model.state_dict())
    loaded = load_model(run)
    assert all(torch.equal(v, loaded.state_dict()[k]) for k, v in model.state_dict().items())
    rows = _rows(run)
    steps = [r for r in rows if "step" in r]
    epochs = [r for r in rows if "train_loss" in r]
    assert [(r["epoch"], r["step"]) for r in steps] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert all(r["total"] > 0 and "collision_hazard" in r for r in steps)
    assert [r["epoch"] for r in epochs] == [0, 1] and epochs[1]["val"]["samples"] == 4
    assert len(logged) == 4 and "epoch 2/2" in logged[-1]

    with pytest.raises(SystemExit, match=r"trained with lr = 0\.003, not 0\.0001"):
        train(cfg, TrainConfig(epochs=3, batch_size=4, workers=0), data, run)
    train(cfg, TrainConfig(epochs=3, batch_size=4, lr=3e-3, workers=0), data, run,
          log=logged.append)  # more epochs: a resume
    assert "resuming" in logged[4]
    assert [r["epoch"] for r in _rows(run) if "train_loss" in r] == [0, 1, 2]
    assert json.loads((run / "train_config.json").read_text())["epochs"] == 3


def test_evaluate_gives_table_2_on_a_loader():
    data = SyntheticDataset(6)
    table = evaluate(DriveCoTAgent(tiny_config()), DataLoader(data, batch_size=4),
                     torch.device("cpu"))
    assert table["samples"] == 6
    assert set(table["decision_f1"]) >= {"SpeedLimit", "Brake"}
    assert set(table["path_accuracy_pct"]) == {"Straight", "Turn", "LaneChange"}
    assert "light_hazard" in table["aspect_accuracy"]


def test_config_from_name_or_file_with_overrides(tmp_path):
    assert _config("cpu-small", ["enc_layers=3", "backbone=light_video"]).enc_layers == 3
    path = tmp_path / "c.json"
    path.write_text(json.dumps(tiny_config().to_dict()))
    cfg = _config(str(path), ["image_hw=[64, 96]"])
    assert cfg.image_hw == (64, 96) and cfg.d_model == 32


def test_train_config_types_are_checked():
    with pytest.raises(ValueError, match="TrainConfig: lr = '1e-4' must be float"):
        TrainConfig(lr="1e-4")
