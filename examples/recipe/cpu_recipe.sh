#!/usr/bin/env bash
# The default agent's CPU recipe (agent/weights/default/MODEL_CARD.md), command by command.
# About 2 hours on 2 cores; every step resumes when run again (generation skips finished
# scenarios, training resumes its run folder, evaluation and DAgger skip what is complete).
# OUT (default: recipe_out) holds routes, datasets, runs and evaluations.
set -euo pipefail
OUT=${OUT:-recipe_out}
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$OUT"

# 1. Fresh training routes (never the built-in eval set).
for seed in 101 102 103 104; do
  drivecot-routes generate --n 40 --seed $seed --split train --out "$OUT/train$seed.xml"
done

# 2. Expert data: standing starts (the ego at rest, its lead-in recorded) and moving starts.
drivecot-generate --routes "$OUT/train101.xml" --out "$OUT/data/standing" --workers 2 \
    --config "$HERE/standing_starts.json"
drivecot-generate --routes "$OUT/train102.xml" --out "$OUT/data/moving" --workers 2 \
    --config "$HERE/moving_starts.json"

# 3. The agent on a frozen ImageNet EfficientNet-Lite0 trunk (its features are computed once
#    per frame into DATA/cache/), 8 epochs; writes best.pt and calibration.json.
drivecot-train --data "$OUT/data/standing" "$OUT/data/moving" --config cpu-effnet \
    --out "$OUT/runs/base" --epochs 8 --batch-size 32 --lr 3e-4 --workers 0

# 4. Two DAgger rounds, each on fresh routes: the agent drives, the expert in shadow labels
#    every sample and drives a beta share of the 2-4 s segments (round 1: 0.3, round 2: 0.15);
#    each round fine-tunes on every dataset so far and evaluates closed loop (rounds.md).
#    Round 2 weighs the waypoint loss 1.0 (not 0.1): with 0.1 the waypoints stayed straight
#    where the route pulls out of a parking spot (ParkingExit), even on training samples.
drivecot-dagger --init "$OUT/runs/base" --data "$OUT/data/standing" "$OUT/data/moving" \
    --routes "$OUT/train103.xml" --out "$OUT/dagger" --rounds 1 --beta 0.3 \
    --gen-config "$HERE/on_policy.json" --epochs 4
drivecot-dagger --init "$OUT/runs/base" --data "$OUT/data/standing" "$OUT/data/moving" \
    --routes "$OUT/train104.xml" --out "$OUT/dagger" --rounds 2 --beta 0.3 \
    --gen-config "$HERE/on_policy.json" --epochs 3 --set waypoint_weight=1.0

# 5. A round on parking exits (the agent did not pull out of parking spots: 22 of the ~950
#    scenarios so far start in one): routes holding only ParkingExit, the expert driving
#    from the spot (standing starts) and round 2's agent driving with the expert in shadow
#    (beta 0.2), then 3 epochs on all six datasets.
drivecot-routes generate --n 40 --seed 301 --split train --types ParkingExit --out "$OUT/pe301.xml"
drivecot-routes generate --n 40 --seed 302 --split train --types ParkingExit --out "$OUT/pe302.xml"
drivecot-generate --routes "$OUT/pe301.xml" --out "$OUT/data/parking" --workers 2 \
    --config "$HERE/standing_starts.json"
drivecot-generate --routes "$OUT/pe302.xml" --out "$OUT/data/parking_on_policy" --workers 2 \
    --config "$HERE/on_policy.json" --driver "ckpt:$OUT/dagger/round2/run/best.pt" \
    --beta 0.2 --round 3 --seed 1
drivecot-train --data "$OUT/data/standing" "$OUT/data/moving" "$OUT/dagger/round1/data" \
    "$OUT/dagger/round2/data" "$OUT/data/parking" "$OUT/data/parking_on_policy" \
    --config "$OUT/dagger/round2/run/config.json" --init "$OUT/dagger/round2/run/best.pt" \
    --out "$OUT/runs/parking" --epochs 3 --batch-size 32 --lr 1e-4 --workers 0

# 5b. The light view (agent/light.py): a small CNN on the front camera's upper rows at the
#     dataset's resolution, for the light state and hazard the main heads cannot read
#     (6 epochs: 28 min here at 24-35 samples/s, beside closed-loop evaluations).
drivecot-train-light --data "$OUT/data/standing" "$OUT/data/moving" "$OUT/dagger/round1/data" \
    "$OUT/dagger/round2/data" "$OUT/data/parking" "$OUT/data/parking_on_policy" \
    --out "$OUT/runs/parking" --epochs 6

# 6. Round 4, the near route point: step 5's weights widened to take the route point 5 m
#    ahead (`--set near_point=true`: the GRU's new input columns start at zero), fine-tuned
#    3 epochs on fresh data recorded with it: the expert from parking spots and on standing /
#    moving starts, step 5's agent with the expert in shadow on train and parking-exit routes.
drivecot-routes generate --n 60 --seed 403 --split train --types ParkingExit --out "$OUT/pe403.xml"
drivecot-routes generate --n 60 --seed 404 --split train --types ParkingExit --out "$OUT/pe404.xml"
for seed in 205 206 207; do
  drivecot-routes generate --n 40 --seed $seed --split train --out "$OUT/train$seed.xml"
done
R4="$OUT/data/r4"
drivecot-generate --routes "$OUT/pe403.xml" --out "$R4/pe" --workers 2 --config "$HERE/standing_starts.json"
drivecot-generate --routes "$OUT/pe404.xml" --out "$R4/pe_onpol" --workers 2 \
    --config "$HERE/on_policy.json" --driver "ckpt:$OUT/runs/parking/best.pt" --beta 0.2 --round 4 --seed 7
drivecot-generate --routes "$OUT/train206.xml" --out "$R4/standing" --workers 2 \
    --config "$HERE/standing_starts.json"
drivecot-generate --routes "$OUT/train207.xml" --out "$R4/moving" --workers 2 \
    --config "$HERE/moving_starts.json"
drivecot-generate --routes "$OUT/train205.xml" --out "$R4/onpol" --workers 2 \
    --config "$HERE/on_policy.json" --driver "ckpt:$OUT/runs/parking/best.pt" --beta 0.15 --round 4 --seed 8
drivecot-train --data "$R4/onpol" "$R4/pe_onpol" "$R4/standing" "$R4/moving" "$R4/pe" \
    --config "$OUT/runs/parking/config.json" --set near_point=true --init "$OUT/runs/parking/best.pt" \
    --out "$OUT/runs/round4" --epochs 3 --batch-size 32 --lr 1e-4 --workers 0

# 7. Closed loop on the built-in eval set over 3 world seeds.
drivecot-eval --agent "ckpt:$OUT/runs/round4/best.pt" --routes eval --repetitions 3 \
    --workers 2 --out "$OUT/eval_x3"
