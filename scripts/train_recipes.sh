#!/usr/bin/env bash
# Trains quick-run recipes over several seeds, one run at a time, for benchmarks/bench_levers.py:
# configs/experiments/recipe_<name>.toml with seed S goes to runs/recipe_quick/<name> (S = 0) or
# runs/recipe_quick/<name>_s<S>. A finished run (model.pt present) is skipped, an interrupted one
# resumed from its checkpoint, so the script can be started again after a session ends.
# Usage: bash scripts/train_recipes.sh "baseline l2maps height" "0 1 2"
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate
for seed in $2; do
  for name in $1; do
    out="runs/recipe_quick/$name"; [ "$seed" = 0 ] || out="${out}_s$seed"
    [ -f "$out/model.pt" ] && { echo "done: $out"; continue; }
    mkdir -p "$out"
    echo "training $out ($(date -u +%H:%M:%S))"
    svbrdf-train --config "configs/experiments/recipe_$name.toml" --seed "$seed" --out "$out" --resume \
      > "$out/train.log" 2>&1
  done
done
