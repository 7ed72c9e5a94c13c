#!/bin/bash
# The pattern lever for the metal decision (benchmarks/metal_ambiguity.py part 1b: a step screen keeps
# rough metals 3-4x further from any dielectric than the constant screen): the pattern ablation's
# config (configs/ablation.toml, 32 x 32, 5000 steps) under the constant and the step screen, for each
# seed given (default 0 1 2), two runs at a time on one core each, as benchmarks/ablation.py trains them.
#   runs/metal_patterns/run.sh 0 1 2
cd "$(dirname "$0")/../.."
export POCL_MAX_PTHREAD_COUNT=1 OMP_NUM_THREADS=1
train() { python -m cli.svbrdf_train --config configs/ablation.toml --out "runs/metal_patterns/$1_s$2" --pattern "$1" --seed "$2" --resume > "runs/metal_patterns/$1_s$2.log" 2>&1; }
for seed in ${@:-0 1 2}; do
  train constant $seed & train step $seed & wait
done
