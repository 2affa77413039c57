"""Run folders: the model as a plain state_dict (`model.pt`) next to its JSON config
(`config.json`), and the training state for resuming (`train_state.pt`: optimizer, schedule,
epoch). Everything loads with `torch.load(..., weights_only=True)`; files are written to a
temporary name and renamed, so a killed run never leaves a torn checkpoint."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from torch import nn

from agent.config import AgentConfig
from agent.model import DriveCoTAgent, WaypointGRU
from sim.fields import from_mapping, read_json_object

MODEL_FILE, CONFIG_FILE, STATE_FILE = "model.pt", "config.json", "train_state.pt"
BEST_FILE = "best.pt"  # the epoch with the best validation score (else the last one)
DEFAULT_RUN = Path(__file__).parent / "weights" / "default"
"""The shipped default agent (its MODEL_CARD.md says how it was made): `ckpt:default`."""


def _save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def save_model(run: Path, model: nn.Module, cfg: AgentConfig, name: str = MODEL_FILE) -> None:
    run.mkdir(parents=True, exist_ok=True)
    (run / CONFIG_FILE).write_text(json.dumps(cfg.to_dict(), indent=1))
    _save(model.state_dict(), run / name)


def run_and_weights(path: str | Path) -> tuple[Path, Path]:
    """(run folder, weights file) of a run folder (its model.pt, or its best.pt where it has
    no model.pt, as a shipped folder such as agent/weights/default) or of a weights file in
    one (RUN/best.pt), "default" the shipped agent's best.pt; a clear error when neither
    exists."""
    path = DEFAULT_RUN / BEST_FILE if str(path) == "default" else Path(path)
    run, weights = (path.parent, path) if path.suffix == ".pt" else (path, path / MODEL_FILE)
    if path.suffix != ".pt" and not weights.is_file() and (path / BEST_FILE).is_file():
        weights = path / BEST_FILE
    for p in (weights, run / CONFIG_FILE):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file (expected a drivecot-train run folder "
                                    f"or a .pt file inside one)")
    return run, weights


def load_model(path: str | Path, map_location: str | torch.device = "cpu") -> DriveCoTAgent:
    """The model of a run folder or weights file (`run_and_weights`), in eval mode. Its
    backbone is built without pretrained weights (the state_dict holds them all, a frozen
    trunk's included). A config.json without "near_point" was written before that field
    existed: its model has no near point."""
    run, weights = run_and_weights(path)
    values = read_json_object(run / CONFIG_FILE)
    values.setdefault("near_point", False)  # a run saved before the field existed
    values |= {"pretrained": False, "pretrained_path": None}
    model = DriveCoTAgent(from_mapping(AgentConfig, values, where=str(run / CONFIG_FILE)))
    model.load_state_dict(torch.load(weights, map_location=map_location, weights_only=True))
    return model.eval()


FUSE_WEIGHT = "backbone.fuse.0.weight"


def init_state(model: DriveCoTAgent, source: DriveCoTAgent) -> dict[str, torch.Tensor]:
    """The state dict that starts `model` from another run's `source` (drivecot-train
    --init): the source's tensors, all of the same shape; a `multiscale` EfficientNet model
    may start from a single-scale one, its fusion widened (`PretrainedVideoNet.widened_fuse`:
    it then computes what the source does, and training adds the stride-16 features), and a
    model with the near point from one without (`WaypointGRU.widened`, alike)."""
    state = source.state_dict()
    if model.cfg.multiscale and not source.cfg.multiscale and FUSE_WEIGHT in state:
        state[FUSE_WEIGHT] = model.backbone.widened_fuse(state[FUSE_WEIGHT])
    if model.cfg.near_point and not source.cfg.near_point:
        state = WaypointGRU.widened(state, "gru.")
    return state


def save_train_state(run: Path, state: dict[str, Any]) -> None:
    _save(state, run / STATE_FILE)


def load_train_state(run: Path, map_location: str | torch.device = "cpu"
                     ) -> dict[str, Any] | None:
    path = run / STATE_FILE
    return torch.load(path, map_location=map_location, weights_only=True) if path.exists() else None
