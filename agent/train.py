"""Training DriveCoT-Agent: `drivecot-train --data DIR --config cpu-small --out RUN`.

AdamW with a cosine schedule over all steps; bf16 autocast on CUDA; DistributedDataParallel
when started by torchrun (WORLD_SIZE > 1 in the environment). The run folder holds the model
(`model.pt` + `config.json`, see agent.checkpoint) after every epoch, `best.pt` from the epoch
with the best validation macro-F1 of the final decisions (the lowest training loss without
validation), `calibration.json` (agent.calibration: the binary heads' thresholds, fitted on
the validation split for `best.pt`), the training state to
resume from (an existing run folder is resumed), and `metrics.jsonl`: one JSON object per
logged step ({"epoch", "step", "lr", "samples_per_s", loss terms}) and per epoch
({"epoch", "train_loss", "val": Table 2 of agent.metrics when a validation set is given}).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import Dataset, DistributedSampler

from agent.augment import StaticVideoAugment
from agent.calibration import calibrate, save_calibration
from agent.checkpoint import (
    BEST_FILE,
    init_state,
    load_model,
    load_train_state,
    save_model,
    save_train_state,
)
from agent.config import AgentConfig, get_config
from agent.data import clip_loader, write_dataset_info
from agent.eval_open import evaluate, macro_f1
from agent.features import model_split
from agent.losses import agent_loss
from agent.model import DriveCoTAgent, model_inputs
from sim.fields import check_field_types


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings; `lr` is the peak learning rate, `batch_size` per process. A JSON
    file of any subset of them loads with `sim.fields.from_file(TrainConfig, path)`."""

    epochs: int = 20
    batch_size: int = 8
    lr: float = 1e-4
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    workers: int = 2
    log_every: int = 50
    seed: int = 0

    def __post_init__(self) -> None:
        check_field_types(self)


TRAIN_CONFIG = "train_config.json"
RESULT_FREE = ("epochs", "workers", "log_every")  # what a resume may change (more epochs)


def check_train_config(run: Path, tcfg: TrainConfig) -> None:
    """Keep `tcfg` in the run folder (train_config.json); refuse to resume a run trained with
    other settings, naming the field (a resume may train more epochs, with other workers and
    log cadence)."""
    path = Path(run) / TRAIN_CONFIG
    now = dataclasses.asdict(tcfg)
    if path.exists():
        old = json.loads(path.read_text())
        for k, v in now.items():
            if k not in RESULT_FREE and k in old and old[k] != v:
                raise SystemExit(f"drivecot-train: {run} was trained with {k} = {old[k]!r}, "
                                 f"not {v!r}: resume with the same settings or use another "
                                 f"--out")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(now, indent=1))


def _distributed() -> tuple[int, int, torch.device]:
    """(rank, world size, device); joins the process group when torchrun started us."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    cuda = torch.cuda.is_available()
    if world > 1:
        dist.init_process_group("nccl" if cuda else "gloo")
        local = int(os.environ.get("LOCAL_RANK", "0"))
        if cuda:
            torch.cuda.set_device(local)
        return dist.get_rank(), world, torch.device("cuda", local) if cuda else torch.device("cpu")
    return 0, 1, torch.device("cuda" if cuda else "cpu")


def train(cfg: AgentConfig, tcfg: TrainConfig, train_set: Dataset, run: Path,
          val_set: Dataset | None = None, log: Callable[[str], None] = print,
          init: Path | None = None) -> DriveCoTAgent:
    """Trains (or resumes the run in `run`) and returns the trained model."""
    rank, world, device = _distributed()
    if rank == 0:
        check_train_config(run, tcfg)
    torch.manual_seed(tcfg.seed)
    model = DriveCoTAgent(cfg).to(device)
    if init is not None:  # fine-tuning: start from another run's weights (agent.checkpoint)
        model.load_state_dict(init_state(model, load_model(init, device)))
    sampler = DistributedSampler(train_set, shuffle=True, seed=tcfg.seed) if world > 1 else None
    batches = clip_loader(train_set, batch_size=tcfg.batch_size, shuffle=sampler is None,
                          sampler=sampler, num_workers=tcfg.workers, drop_last=True,
                          pin_memory=device.type == "cuda")
    total = max(tcfg.epochs * len(batches), 1)
    opt = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: 0.5 * (1.0 + math.cos(math.pi * min(s, total) / total)))
    start, best = 0, -math.inf
    state = load_train_state(run, device)
    if state is not None:
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["schedule"])
        start = int(state["epoch"]) + 1
        best = float(state.get("best", best))
        log(f"resuming {run} after epoch {start - 1}")
    net = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda"
                                  else None) if world > 1 else model
    metrics = run / "metrics.jsonl"
    run.mkdir(parents=True, exist_ok=True)
    for epoch in range(start, tcfg.epochs):
        if sampler is not None:
            sampler.set_epoch(epoch)
        net.train()
        losses, t0 = [], time.perf_counter()
        for step, batch in enumerate(batches):
            batch = {k: v.to(device, non_blocking=True) for k, v in batch.items()}
            with torch.autocast(device.type, torch.bfloat16, enabled=device.type == "cuda"):
                terms = agent_loss(net(*model_inputs(batch)), batch, cfg)
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
            opt.step()
            sched.step()
            losses.append(terms["total"].item())
            if rank == 0 and (step % tcfg.log_every == 0 or step == len(batches) - 1):
                rate = (step + 1) * tcfg.batch_size * world / (time.perf_counter() - t0)
                row = {"epoch": epoch, "step": step, "lr": sched.get_last_lr()[0],
                       "samples_per_s": round(rate, 2)} | {
                           k: round(v.item(), 5) for k, v in terms.items()}
                _append(metrics, row)
                log(f"epoch {epoch + 1}/{tcfg.epochs} step {step + 1}/{len(batches)} "
                    f"loss {row['total']:.4f} ({rate:.1f} samples/s)")
        if rank == 0:
            row = {"epoch": epoch, "train_loss": sum(losses) / max(len(losses), 1)}
            score = -row["train_loss"]
            if val_set is not None:
                row["val"] = evaluate(model, clip_loader(val_set, batch_size=tcfg.batch_size,
                                                         num_workers=tcfg.workers), device)
                score = macro_f1(row["val"])
            _append(metrics, row)
            save_model(run, model, cfg)
            if score > best:
                best = score
                save_model(run, model, cfg, BEST_FILE)
            save_train_state(run, {"model": model.state_dict(), "optimizer": opt.state_dict(),
                                   "schedule": sched.state_dict(), "epoch": epoch,
                                   "best": best})
        if world > 1:
            dist.barrier()
    if world > 1:
        dist.destroy_process_group()
    return model


def _append(path: Path, row: dict) -> None:
    with path.open("a") as f:
        f.write(json.dumps(row) + "\n")


def _config(name_or_path: str, overrides: list[str]) -> AgentConfig:
    """A registered config or a JSON file, with KEY=VALUE overrides (VALUE parsed as JSON,
    else taken as a string)."""
    values = {}
    for item in overrides:
        key, _, raw = item.partition("=")
        try:
            values[key] = json.loads(raw)
        except json.JSONDecodeError:
            values[key] = raw
    if Path(name_or_path).is_file():
        return AgentConfig.from_dict(AgentConfig.from_file(name_or_path).to_dict() | values)
    return AgentConfig.from_dict(get_config(name_or_path).to_dict() | values)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, nargs="+", required=True,
                    help="dataset folder(s): their splits are read together")
    ap.add_argument("--config", default="cpu-small", help="registered config name or JSON file")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config field (repeatable), e.g. --set enc_layers=3")
    ap.add_argument("--out", type=Path, required=True, help="run folder (resumed if present)")
    ap.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    ap.add_argument("--batch-size", type=int, default=TrainConfig.batch_size)
    ap.add_argument("--lr", type=float, default=TrainConfig.lr)
    ap.add_argument("--workers", type=int, default=TrainConfig.workers)
    ap.add_argument("--log-every", type=int, default=TrainConfig.log_every)
    ap.add_argument("--static-video", action="store_true",
                    help="add the static-video copies of collision samples (fine-tuning)")
    ap.add_argument("--no-val", action="store_true", help="skip the val split after each epoch")
    ap.add_argument("--init", type=Path, default=None,
                    help="start from these weights (RUN or RUN/best.pt): fine-tuning")
    ap.add_argument("--preload", action="store_true",
                    help="decode every frame once into memory (fast epochs at small sizes)")
    args = ap.parse_args(argv)
    cfg = _config(args.config, args.set)
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    write_dataset_info(args.data, args.out)
    model = DriveCoTAgent(cfg)  # a frozen trunk computes the features of the splits

    def split(name: str, train_split: bool) -> Dataset:
        return model_split(args.data, name, model, only_ok=train_split, preload=args.preload,
                           log=log)

    train_set = split("train", True)
    if args.static_video:
        train_set = StaticVideoAugment(train_set)
    val_set = None if args.no_val else split("val", False)
    tcfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                       workers=args.workers, log_every=args.log_every)
    train(cfg, tcfg, train_set, args.out, val_set, init=args.init, log=log)
    if val_set is not None and cfg.direct_decision is False:
        best = load_model(args.out / BEST_FILE)
        cal = calibrate(best, clip_loader(val_set, batch_size=tcfg.batch_size,
                                          num_workers=tcfg.workers), torch.device("cpu"))
        save_calibration(args.out, cal)
        log(f"calibration.json: {json.dumps(cal['thresholds'])}")

if __name__ == "__main__":
    main()
