"""Training speed of DriveCoT-Agent on this CPU: the default recipe (`cpu-effnet`: frozen
EfficientNet-Lite0 trunk, its features cached per dataset frame, so a step trains the fusion,
the transformer and the heads) against the baseline it replaced (`cpu-small`: the light
backbone trained on decoded images), in the same run, on synthetic batches (speed does not
depend on the values); plus the one-off cost of the cache (trunk frames/s) and the light
view's training (agent.light: its jitter, forward and backward on 448x128 crops).

Prints one JSON object as its last line: train samples/s of each, their ratio, the trunk's
frames/s (all views of a frame), the light view's train samples/s, batch sizes, threads.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np
import torch

from agent.config import get_config
from agent.heads import class_heads, regression_heads
from agent.light import LightConfig, LightNet, jitter, light_loss
from agent.losses import agent_loss
from agent.model import DriveCoTAgent, model_inputs


def batch(cfg, b: int, features: bool, rng: torch.Generator) -> dict[str, torch.Tensor]:
    """A synthetic training batch of `b` clips for config `cfg`."""
    out: dict[str, torch.Tensor] = {}
    for h in class_heads(cfg):
        out[h.name] = torch.randint(0, h.classes, (b,), generator=rng)
    for h in regression_heads(cfg):
        out[h.name] = torch.rand(b, generator=rng) * 30.0
    out["ahead_exists"] = torch.randint(0, 2, (b,), generator=rng)
    out["waypoints"] = torch.cumsum(torch.rand(b, 10, 2, generator=rng), dim=1)
    out["ego_speed_kmh"] = torch.rand(b, generator=rng) * 50.0
    out["command"] = torch.randint(1, 7, (b,), generator=rng)
    out["target_point"] = torch.rand(b, 2, generator=rng) * 30.0
    out["near_point"] = torch.rand(b, 2, generator=rng) * 5.0
    v, t = cfg.n_views, cfg.n_frames
    if features:
        h, w = (-(-cfg.image_hw[0] // 32), -(-cfg.image_hw[1] // 32))
        out["features"] = torch.rand(b, v, t, 320, h, w, generator=rng).half()
    else:
        out["images"] = torch.randint(0, 256, (b, v, t, 3, *cfg.image_hw), generator=rng,
                                      dtype=torch.uint8)
    return out


def _rate(loss: Callable[[int], torch.Tensor], opt: torch.optim.Optimizer, b: int,
          steps: int) -> float:
    """Samples/s (batch `b` over the median step) of optimiser steps on `loss(i)`, after two
    warm-up steps."""
    times = []
    for i in range(steps + 2):
        t0 = time.perf_counter()
        value = loss(i)
        opt.zero_grad(set_to_none=True)
        value.backward()
        opt.step()
        if i >= 2:
            times.append(time.perf_counter() - t0)
    return b / float(np.median(times))


def samples_per_s(name: str, b: int, steps: int, features: bool) -> float:
    cfg = get_config(name, pretrained=False) if features else get_config(name)
    torch.manual_seed(0)
    model = DriveCoTAgent(cfg).train()
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    rng = torch.Generator().manual_seed(0)
    batches = [batch(cfg, b, features, rng) for _ in range(2)]
    return _rate(lambda i: agent_loss(model(*model_inputs(batches[i % 2])), batches[i % 2],
                                      cfg)["total"], opt, b, steps)


def trunk_frames_per_s(name: str, frames: int, reps: int) -> float:
    cfg = get_config(name, pretrained=False)
    model = DriveCoTAgent(cfg).eval()
    x = torch.randint(0, 256, (frames * cfg.n_views, 3, *cfg.image_hw), dtype=torch.uint8)
    times = []
    with torch.inference_mode():
        for i in range(reps + 1):
            t0 = time.perf_counter()
            model.frame_features(x)
            if i:
                times.append(time.perf_counter() - t0)
    return frames / float(np.median(times))


def light_samples_per_s(b: int, steps: int) -> float:
    """Training samples/s of the light view (agent.light.train_light's step)."""
    torch.manual_seed(0)
    net = LightNet().train()
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3)
    gen = torch.Generator().manual_seed(0)
    x = torch.randint(0, 256, (b, 3, LightConfig().top_rows, 448), dtype=torch.uint8,
                      generator=gen)
    labels = {"light_state": np.zeros(b, np.int64), "light_hazard": np.zeros(b, np.int64)}
    return _rate(lambda i: light_loss(net(jitter(x, gen)), labels), opt, b, steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=32, help="cpu-effnet batch (the recipe's)")
    ap.add_argument("--baseline-batch", type=int, default=8, help="cpu-small batch")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    default = samples_per_s("cpu-effnet", a.batch, a.steps, features=True)
    baseline = samples_per_s("cpu-small", a.baseline_batch, max(a.steps // 4, 3), False)
    print(json.dumps({
        "cpu_effnet_train_samples_per_s": round(default, 1),
        "cpu_small_train_samples_per_s": round(baseline, 1),
        "ratio": round(default / baseline, 2),
        "cpu_effnet_trunk_frames_per_s": round(trunk_frames_per_s("cpu-effnet", 8, 5), 1),
        "light_view_train_samples_per_s": round(light_samples_per_s(64, max(a.steps // 4, 3)), 1),
        "batch": a.batch, "baseline_batch": a.baseline_batch, "threads": a.threads}))


if __name__ == "__main__":
    main()
