"""DAgger rounds: `drivecot-dagger --init RUN --data DIR [DIR ...] --routes R.xml --out OUT`.

Round k (1..rounds) runs three steps, each the project's own command, each resumable (a step
whose output is complete is skipped, so a killed run started again goes on where it stopped):

1. on-policy data: `drivecot-generate --routes R --driver ckpt:<last run>/best.pt --beta B_k
   --round k` into OUT/round<k>/data: the agent drives, the expert in shadow labels every
   sample and drives a B_k share of the 2-4 s segments (B_k = beta * beta_decay^(k-1));
2. fine-tune: `drivecot-train --init <last run>/best.pt` on every dataset so far (the `--data`
   folders and the rounds' data) into OUT/round<k>/run;
3. closed loop: `drivecot-eval --agent ckpt:OUT/round<k>/run/best.pt --routes EVAL` into
   OUT/round<k>/eval.

OUT/rounds.jsonl and OUT/rounds.md get one row per round (round 0: the initial run):
samples, beta, DS / RC / IS and the eval's per-head on-policy recall of the hazards.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from agent import evaluate, train
from agent.checkpoint import BEST_FILE
from dataset import generate


def _complete(data: Path) -> bool:
    info = data / "meta" / "info.json"
    return info.exists() and (data / "meta" / "manifest.json").exists()


def _samples(data: Path) -> int:
    return int(json.loads((data / "meta" / "info.json").read_text())["total_rows"])


def _row(k: int, beta: float | None, samples: int | None, eval_dir: Path) -> dict:
    s = json.loads((eval_dir / evaluate.SUMMARY_NAME).read_text())
    g = s["global"]
    row = {"round": k, "beta": beta, "new_samples": samples, "DS": round(g["DS"], 2),
           "RC": round(g["RC"], 2), "IS": round(g["IS"], 3), "eval": str(eval_dir)}
    for head, v in s.get("cot_on_policy", {}).items():
        row[f"{head}_P"], row[f"{head}_R"] = v["all"]["precision"], v["all"]["recall"]
    return row


def _table(rows: list[dict]) -> str:
    keys = ["round", "beta", "new_samples", "DS", "RC", "IS", "collision_hazard_P",
            "collision_hazard_R", "light_hazard_P", "light_hazard_R", "brake_P", "brake_R"]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join("-" if r.get(k) is None else str(r[k]) for k in keys) + " |"
              for r in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="drivecot-dagger", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--init", type=Path, required=True, help="the starting run folder")
    ap.add_argument("--data", type=Path, nargs="+", required=True,
                    help="the datasets the starting run trained on (kept in every round)")
    ap.add_argument("--routes", required=True, help="route file / set the agent drives")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--beta", type=float, default=0.5, help="expert share in round 1")
    ap.add_argument("--beta-decay", type=float, default=0.5)
    ap.add_argument("--gen-config", type=Path, default=None,
                    help="GenerateConfig JSON (its camera rig must be the training data's)")
    ap.add_argument("--limit", type=int, default=None, help="scenarios per round")
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an AgentConfig override for the fine-tunes (drivecot-train --set)")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--eval-routes", default="eval")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    log = (a.out / "rounds.jsonl")
    a.out.mkdir(parents=True, exist_ok=True)
    rows = [json.loads(x) for x in log.read_text().splitlines()] if log.exists() else []
    done = {r["round"] for r in rows}

    def run_eval(run: Path, out: Path) -> None:  # (it resumes: finished routes are kept)
        evaluate.main(["--agent", f"ckpt:{run / BEST_FILE}", "--routes", a.eval_routes,
                       "--out", str(out), "--workers", str(a.workers)])

    def record(row: dict) -> None:
        rows.append(row)
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        (a.out / "rounds.md").write_text(_table(rows))
        print(json.dumps(row), file=sys.stderr, flush=True)

    if 0 not in done:
        run_eval(a.init, a.out / "round0" / "eval")
        record(_row(0, None, None, a.out / "round0" / "eval"))
    run, datas = a.init, list(a.data)
    for k in range(1, a.rounds + 1):
        beta = a.beta * a.beta_decay ** (k - 1)
        base = a.out / f"round{k}"
        data, nxt = base / "data", base / "run"
        if not _complete(data) or not (nxt / "calibration.json").exists():
            gen = ["--routes", a.routes, "--out", str(data), "--workers", str(a.workers),
                   "--driver", f"ckpt:{(run / BEST_FILE).resolve()}", "--beta", str(beta),
                   "--round", str(k)]
            gen += ["--config", str(a.gen_config)] if a.gen_config else []
            gen += ["--limit", str(a.limit)] if a.limit else []
            if generate.main(gen) != 0:
                print(f"drivecot-dagger: round {k}: some scenarios failed; going on",
                      file=sys.stderr)
            train.main(["--data", *map(str, [*datas, data]), "--config",
                        str(run / "config.json"), "--init", str(run / BEST_FILE), "--out",
                        str(nxt), "--epochs", str(a.epochs), "--lr", str(a.lr),
                        "--batch-size", str(a.batch_size), "--workers", "0",
                        *(x for kv in a.set for x in ("--set", kv))])
        datas.append(data)
        run = nxt
        if k not in done:
            run_eval(run, base / "eval")
            record(_row(k, beta, _samples(data), base / "eval"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
