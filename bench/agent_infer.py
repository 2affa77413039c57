"""DriveCoT-Agent inference speed on a CPU: batch 1, six views x 3 frames, one thread, the full
step (network forward, the CoT record built from the predictions and the expert's `decide`).

`cpu-small` at its resolution (128x224) and `paper` at 384x704 (null when torchvision, the
extra `video`, is not installed). `cpu-effnet` (the default agent's: a frozen trunk) and
`cpu-effnet-ms` (its multiscale variant) as the closed-loop driver runs them: the trunk on
the new frame's views only (the clip's older frames were computed at their own inference),
then the rest on the clip's trunk features; `cpu_effnet_light` adds the light view
(agent.light: a small CNN on the front camera's upper 448x128 px) as the shipped default
agent runs it. Random weights and images: speed does not depend on them.
Prints one JSON object as its last line: cpu_small_fps, cpu_effnet_fps,
cpu_effnet_light_fps, cpu_effnet_ms_fps, paper_fps (median over the timed steps),
parameter counts, device; trunk_ms (the frozen trunk on one frame's three views) and
trunk_traced_vs_eager, its speed against the same folded network run eagerly (the baseline
before the trunk was traced), interleaved in the same run.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import importlib.util
import json
import platform
import time

import numpy as np
import torch

from agent.backbones import TrunkPass
from agent.config import get_config
from agent.decision import final_decisions
from agent.light import LightConfig, LightNet, with_light_view
from agent.model import MODEL_INPUTS, DriveCoTAgent, count_parameters

INPUTS = {"ego_speed_kmh": torch.tensor([40.0]), "command": torch.tensor([4]),
          "target_point": torch.tensor([[30.0, 0.0]]), "near_point": torch.tensor([[5.0, 0.0]]),
          "speed_limit_kmh": torch.tensor([50.0])}
"""The non-image inputs of one driving step."""


def fps(name: str, steps: int) -> tuple[float, int]:
    """(median steps per second, parameter count) of config `name` over `steps` timed steps."""
    cfg = get_config(name)
    model = DriveCoTAgent(cfg).eval()
    images = torch.randint(0, 256, (1, cfg.n_views, cfg.n_frames, 3, *cfg.image_hw),
                           dtype=torch.uint8)
    times = []
    with torch.inference_mode():
        for i in range(steps + 2):  # two warm-up steps
            t0 = time.perf_counter()
            out = model(images, *(INPUTS[k] for k in MODEL_INPUTS[1:]))
            final_decisions(out, INPUTS)
            if i >= 2:
                times.append(time.perf_counter() - t0)
    return 1.0 / float(np.median(times)), count_parameters(model)


def fps_frozen(name: str, steps: int, light: bool = False) -> tuple[float, int]:
    """fps() of a frozen-trunk config as agent.driver runs it (module docstring), with the
    light view when `light` (its parameters counted)."""
    cfg = get_config(name, pretrained=False)
    model = DriveCoTAgent(cfg).eval()
    view = LightNet().eval() if light else None
    crop = torch.randint(0, 256, (1, 3, LightConfig().top_rows, 448), dtype=torch.uint8)
    frame = torch.randint(0, 256, (cfg.n_views, 3, *cfg.image_hw), dtype=torch.uint8)
    times = []
    with torch.inference_mode():
        old = model.frame_features(frame)
        for i in range(steps + 2):  # two warm-up steps
            t0 = time.perf_counter()
            new = model.frame_features(frame)
            clip = torch.stack([old] * (cfg.n_frames - 1) + [new], dim=1)[None]
            out = model(clip, *(INPUTS[k] for k in MODEL_INPUTS[1:]))
            thresholds = None
            if view is not None:
                out, thresholds = with_light_view(out, None, view(crop),
                                                  0.0)
            final_decisions(out, INPUTS, thresholds)
            if i >= 2:
                times.append(time.perf_counter() - t0)
    extra = count_parameters(view) if view is not None else 0
    return 1.0 / float(np.median(times)), count_parameters(model) + extra


def trunk_speedup(steps: int) -> tuple[float, float]:
    """(median ms of the frozen trunk on one frame's three views as the driver runs it: folded,
    traced and frozen (agent.backbones.FrozenTrunk), its ratio to the same folded network run
    eagerly: the baseline before the trace)."""
    cfg = get_config("cpu-effnet", pretrained=False)
    trunk = DriveCoTAgent(cfg).eval().backbone.trunk
    eager = TrunkPass(trunk._fused(), trunk.blocks, trunk.fine).eval()
    x = torch.rand(cfg.n_views, 3, *cfg.image_hw)
    times: dict[str, list[float]] = {"traced": [], "eager": []}
    with torch.inference_mode():
        for i in range(steps + 2):  # interleaved, two warm-up rounds
            for name, f in (("traced", trunk), ("eager", eager)):
                t0 = time.perf_counter()
                f(x)
                if i >= 2:
                    times[name].append(time.perf_counter() - t0)
    traced, base = (float(np.median(times[k])) for k in ("traced", "eager"))
    return 1e3 * traced, base / traced


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=50, help="timed steps of cpu-small")
    ap.add_argument("--paper-steps", type=int, default=3, help="timed steps of paper")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    small_fps, small_params = fps("cpu-small", args.steps)
    effnet_fps, effnet_params = fps_frozen("cpu-effnet", args.steps)
    light_fps, light_params = fps_frozen("cpu-effnet", args.steps, light=True)
    ms_fps, ms_params = fps_frozen("cpu-effnet-ms", args.steps)
    trunk_ms, trunk_ratio = trunk_speedup(args.steps)
    paper_fps, paper_params = (fps("paper", args.paper_steps)
                               if importlib.util.find_spec("torchvision") else (None, None))
    print(json.dumps({
        "cpu_small_fps": round(small_fps, 1), "cpu_effnet_fps": round(effnet_fps, 1),
        "cpu_effnet_light_fps": round(light_fps, 1), "cpu_effnet_light_params": light_params,
        "cpu_effnet_ms_fps": round(ms_fps, 1), "cpu_effnet_ms_params": ms_params,
        "trunk_ms": round(trunk_ms, 1), "trunk_traced_vs_eager": round(trunk_ratio, 2),
        "paper_fps": None if paper_fps is None else round(paper_fps, 3),
        "cpu_small_params": small_params, "cpu_effnet_params": effnet_params,
        "paper_params": paper_params,
        "cpu_small_hw": list(get_config("cpu-small").image_hw),
        "paper_hw": list(get_config("paper").image_hw),
        "device": f"cpu, 1 thread ({cpu_name()}), torch {torch.__version__}",
    }))


if __name__ == "__main__":
    main()
