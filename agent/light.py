"""The light view: a small CNN that reads the traffic light from the front camera's upper rows
at the dataset's own resolution, beside the main network.

Why it exists: at the main network's 128x224 input a lamp 20 m ahead is about one pixel, and
the frozen ImageNet trunk keeps "a traffic light is there" but not its colour
(docs/results/where_the_ds_goes.md): the main light-state head reads most red lamps green,
and the light-hazard head learnt "a light ahead, standing still". This net sees the upper
`top_rows` of `view` (448x128 px of a 448x256 frame: every lamp of the rig lies there) of
the current frame only and predicts the CoT's `light_state` (4 classes, LightState) and
`light_hazard` (2). It is not given the ego speed: at rest the main heads learnt to read
standing still as a hazard (the inertia problem); here the hazard has to come from the lamp.

A run folder holds it as `light.pt` (config and state dict) with `light.json` (its validation
figures and the hazard threshold, calibrated there as agent.calibration does); the closed-loop
driver (agent.driver, `DriverConfig.light_net`) and drivecot-eval-open use its two light
fields in the CoT, not the main network's, where the run has one. The crops of every dataset
frame are decoded once, into the dataset's `cache/`. Train it into a run folder (resumed per
epoch):

    python -m agent.light --data DIR [DIR ...] --out RUN [--epochs 6]
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agent.calibration import best_threshold
from agent.data import with_split
from agent.decision import margin
from dataset.reader import ClipDataset
from dataset.shards import MANIFEST
from sim.fields import from_mapping
from sim.types import LightState

LIGHT_FILE, LIGHT_INFO, LIGHT_STATE = "light.pt", "light.json", "light_train.pt"
CACHE_DIR = "cache"
N_STATES = len(LightState)


@dataclass(frozen=True)
class LightConfig:
    """view: the camera column; top_rows: rows from the top of its frame (px, the dataset's
    resolution); widths: channels of the conv stages (each stride 2); grid: the (rows, cols)
    cells the last map is max-pooled to (where a lamp is, coarsely)."""

    view: str = "CAM_FRONT"
    top_rows: int = 128
    widths: tuple[int, ...] = (16, 32, 48, 64)
    grid: tuple[int, int] = (2, 4)

    def __post_init__(self) -> None:
        if self.top_rows < 8 or not self.widths:
            raise ValueError(f"LightConfig: top_rows {self.top_rows} must be >= 8 and widths "
                             f"{self.widths} at least one stage")


class LightNet(nn.Module):
    """crop (B, 3, h, W) uint8 RGB (the upper rows of the view) -> {"light_state": (B, 4)
    logits, "light_hazard": (B, 2) logits}."""

    def __init__(self, cfg: LightConfig = LightConfig()):
        super().__init__()
        self.cfg = cfg
        layers: list[nn.Module] = []
        c_in = 3
        for c in cfg.widths:
            layers += [nn.Conv2d(c_in, c, 3, 2, 1, bias=False), nn.BatchNorm2d(c),
                       nn.ReLU(inplace=True)]
            c_in = c
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(c_in * cfg.grid[0] * cfg.grid[1], 64),
                                  nn.ReLU(inplace=True), nn.Dropout(0.2),
                                  nn.Linear(64, N_STATES + 2))

    def forward(self, crop: torch.Tensor) -> dict[str, torch.Tensor]:
        f = self.trunk(crop.float() / 127.5 - 1.0)
        o = self.head(F.adaptive_max_pool2d(f, self.cfg.grid).flatten(1))
        return {"light_state": o[:, :N_STATES], "light_hazard": o[:, N_STATES:]}


def crop(frame: np.ndarray, cfg: LightConfig) -> np.ndarray:
    """The net's input of a (..., 3, H, W) frame of the view: its upper `top_rows` rows."""
    return frame[..., : cfg.top_rows, :]


# --- crops of a dataset split, cached beside it ---------------------------------------------

def crop_cache(root: Path, split: str, cfg: LightConfig,
               log: Callable[[str], None] | None = None) -> tuple[np.ndarray, dict]:
    """((rows, 3, top_rows, W) uint8 memmap of the split's crops, the split's labels as
    ClipDataset has them). Computed once into `<root>/cache/light-<digest>.npy` (digest of
    the split's shards, the view and top_rows), written to a temporary name and renamed."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    clips = ClipDataset(root, split=split, frames=1, cameras=(cfg.view,))
    manifest = json.loads((clips.root / MANIFEST).read_text())
    key = {"shards": [s["sha256"] for s in manifest["shards"] if s in clips.shards],
           "view": cfg.view, "top_rows": cfg.top_rows}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    path = clips.root / CACHE_DIR / f"light-{digest}.npy"
    if not path.exists():
        n, (h, w) = len(clips), clips.hw
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
        out = np.lib.format.open_memmap(tmp, "w+", np.uint8, (n, 3, cfg.top_rows, w))
        frame = np.empty((1, 3, h, w), np.uint8)
        t0 = time.perf_counter()
        for r in range(n):
            clips._decode_row(r, frame)
            out[r] = crop(frame[0], cfg)
            if r % 2000 == 0 or r == n - 1:
                log(f"light crops {root.name}/{split}: {r + 1}/{n} "
                    f"({(r + 1) / (time.perf_counter() - t0):.0f} frames/s)")
        out.flush()
        del out
        os.replace(tmp, path)
    return np.load(path, mmap_mode="r"), clips.labels


def light_split(data: Sequence[Path], split: str, cfg: LightConfig
                ) -> tuple[list[np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """(crops per folder, labels of all rows concatenated, (rows, 2) folder and row) of the
    folders in `data` that have the split, in that order."""
    crops, labels, where = [], [], []
    for d in with_split(data, split):
        c, lab = crop_cache(d, split, cfg)
        crops.append(c)
        labels.append(lab)
        where.append(np.stack([np.full(len(c), len(crops) - 1), np.arange(len(c))], axis=1))
    names = ("light_state", "light_hazard")
    return crops, {n: np.concatenate([lab[n] for lab in labels]) for n in names}, \
        np.concatenate(where)


def _batch(crops: list[np.ndarray], where: np.ndarray, idx: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.stack([crops[p][r] for p, r in where[idx]]))


def jitter(x: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Brightness and contrast jitter per sample (never hue: the colour is the label) and a
    sideways shift of up to 1/16 of the width (zero fill): (B, 3, h, W) uint8 -> float in
    0..255."""
    b = x.shape[0]
    gain = 0.7 + 0.6 * torch.rand(b, 1, 1, 1, generator=gen)
    bias = 40.0 * (torch.rand(b, 1, 1, 1, generator=gen) - 0.5)
    y = (x.float() * gain + bias).clamp(0, 255)
    w = y.shape[3]
    d = int(torch.randint(-(w // 16), w // 16 + 1, (1,), generator=gen))
    y = torch.roll(y, d, dims=3)
    if d > 0:
        y[..., :d] = 0
    elif d < 0:
        y[..., d:] = 0
    return y


def hazard_margin(logits: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """(B,) the light hazard's logit margin where the view reads the lamp red or yellow (its
    state's argmax), -inf elsewhere: the expert's hazard is a red or yellow light whose
    trigger the safety box reaches, so a hazard the view sees with a green, or no, lamp
    is no hazard (a CoT consistent in itself)."""
    red = torch.isin(logits["light_state"].argmax(dim=1),
                     torch.tensor([int(LightState.RED), int(LightState.YELLOW)]))
    return torch.where(red, margin(logits["light_hazard"], 1), -torch.inf)


def light_loss(out: Mapping[str, torch.Tensor], labels: Mapping[str, np.ndarray]
               ) -> torch.Tensor:
    """Cross-entropy of the light state plus that of the light hazard, batch means."""
    return sum(F.cross_entropy(out[k], torch.from_numpy(labels[k]))
               for k in ("light_state", "light_hazard"))


def predict(net: LightNet, crops: list[np.ndarray], where: np.ndarray, batch: int = 128
            ) -> dict[str, np.ndarray]:
    """{"light_state": (N, 4) logits, "light_hazard": (N, 2) logits} of the rows `where`."""
    net.eval()
    outs: dict[str, list[np.ndarray]] = {"light_state": [], "light_hazard": []}
    with torch.inference_mode():
        for s in range(0, len(where), batch):
            o = net(_batch(crops, where, np.arange(s, min(s + batch, len(where)))))
            for k in outs:
                outs[k].append(o[k].numpy())
    return {k: np.concatenate(v) for k, v in outs.items()}


def validation(logits: dict[str, np.ndarray], labels: dict[str, np.ndarray]) -> dict:
    """The light view's figures on labelled rows: state accuracy and confusion (rows: label,
    columns: prediction, LightState order), the hazard threshold of best F1 and that F1."""
    state = logits["light_state"].argmax(1)
    truth = labels["light_state"]
    confusion = np.zeros((N_STATES, N_STATES), np.int64)
    np.add.at(confusion, (truth, state), 1)
    hz = hazard_margin({k: torch.from_numpy(v) for k, v in logits.items()}).numpy()
    thr, f1 = best_threshold(np.maximum(hz, -1e6), labels["light_hazard"].astype(bool))
    lit = truth != int(LightState.NONE)
    return {"state_accuracy": round(float((state == truth).mean()), 4),
            "state_accuracy_lit": round(float((state[lit] == truth[lit]).mean()), 4),
            "confusion": confusion.tolist(), "hazard_threshold": thr,
            "hazard_f1": round(f1, 4), "rows": len(truth)}


def train_light(data: Sequence[Path], out: Path, cfg: LightConfig = LightConfig(),
                epochs: int = 6, batch: int = 64, lr: float = 2e-3, seed: int = 0,
                log: Callable[[str], None] | None = None) -> dict:
    """Train the light view on the train splits of `data` and write RUN/light.pt and
    RUN/light.json (the figures of `validation` on the val splits). Each epoch takes every
    row with a light (state not NONE) and as many rows without one, drawn afresh; the training
    state is saved per epoch and a rerun resumes it."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    crops, labels, where = light_split(data, "train", cfg)
    net = LightNet(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    start, state_path = 0, out / LIGHT_STATE
    if state_path.exists():
        st = torch.load(state_path, weights_only=True)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        start = int(st["epoch"]) + 1
    lit = np.flatnonzero(labels["light_state"] != int(LightState.NONE))
    dark = np.flatnonzero(labels["light_state"] == int(LightState.NONE))
    for epoch in range(start, epochs):
        rng = np.random.default_rng([seed, epoch])
        gen = torch.Generator().manual_seed(seed * 1000 + epoch)
        torch.manual_seed(seed * 1000 + epoch)  # dropout: the same masks when resumed
        order = rng.permutation(np.concatenate(
            [lit, rng.choice(dark, min(len(lit), len(dark)), replace=False)]))
        for g in opt.param_groups:  # cosine over all epochs
            g["lr"] = float(lr * 0.5 * (1 + np.cos(np.pi * epoch / epochs)))
        net.train()
        t0, total = time.perf_counter(), 0.0
        for s in range(0, len(order), batch):
            idx = order[s:s + batch]
            o = net(jitter(_batch(crops, where, idx), gen))
            loss = light_loss(o, {k: v[idx] for k, v in labels.items()})
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        torch.save({"model": net.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch},
                   state_path.with_name(LIGHT_STATE + ".tmp"))
        os.replace(state_path.with_name(LIGHT_STATE + ".tmp"), state_path)
        log(f"light epoch {epoch + 1}/{epochs}: loss {total / len(order):.4f}, "
            f"{len(order) / (time.perf_counter() - t0):.0f} samples/s")
    v_crops, v_labels, v_where = light_split(data, "val", cfg)
    figures = validation(predict(net, v_crops, v_where), v_labels)
    save_light(out, net, figures)
    return figures


def with_light_view(out: Mapping[str, torch.Tensor], thresholds: Mapping[str, float] | None,
                    logits: Mapping[str, torch.Tensor], threshold: float
                    ) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """The main network's outputs and binary-head thresholds with the light view's light
    heads (`logits`, (B, 4) and (B, 2); the hazard as `hazard_margin`) and hazard `threshold`
    in place of its own: the CoT is then assembled and decided from them as from the main
    network's."""
    hz = hazard_margin(logits)
    hazard = torch.stack([torch.zeros_like(hz), hz], dim=1)
    return (dict(out) | {"light_state": logits["light_state"], "light_hazard": hazard},
            dict(thresholds or {}) | {"light_hazard": threshold})


def save_light(run: Path, net: LightNet, figures: dict) -> None:
    tmp = run / (LIGHT_FILE + ".tmp")
    torch.save({"config": asdict(net.cfg), "model": net.state_dict()}, tmp)
    os.replace(tmp, run / LIGHT_FILE)
    (run / LIGHT_INFO).write_text(json.dumps({"config": asdict(net.cfg)} | figures, indent=1))


def load_light(run: Path) -> tuple[LightNet, float] | None:
    """(the run's light view in eval mode, its hazard threshold); None when it has none."""
    path = Path(run) / LIGHT_FILE
    if not path.exists():
        return None
    st = torch.load(path, weights_only=True)
    net = LightNet(from_mapping(LightConfig, st["config"], where=str(path)))
    net.load_state_dict(st["model"])
    info = json.loads((Path(run) / LIGHT_INFO).read_text())
    return net.eval(), float(info["hazard_threshold"])


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m agent.light", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--out", type=Path, required=True, help="the run folder to add it to")
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    figures = train_light(a.data, a.out, epochs=a.epochs, batch=a.batch_size, lr=a.lr,
                          seed=a.seed)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()


__all__ = ["LIGHT_FILE", "LIGHT_INFO", "LightConfig", "LightNet", "crop", "crop_cache",
           "hazard_margin", "jitter", "light_loss", "light_split", "load_light", "predict",
           "save_light", "train_light", "validation", "with_light_view"]
