#!/usr/bin/env bash
# Re-make the bundled example photo and its ground truth (run again whenever the shipped model,
# and so its pattern, changes). The command below is also recorded in the JPEG's ImageDescription.
# Material 1000000021 is a held-out test seed (reconstruct.procedural.test_seeds(22)[21]), a glossy
# leather whose broad mirror reflection of the screen shows on the sample. 2 x 2 sub-samples per
# screen texel: the automatic choice (5 x 5 for its r = 0.05 texels) took 382 s on two busy cores.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${VIRTUAL_ENV:-}" ] && [ -f .venv/bin/activate ]; then . .venv/bin/activate; fi
rm -rf reconstruct/data/example_truth
svbrdf-simulate --seed 1000000021 --out reconstruct/data/example_photo.jpg --width 1600 --height 1200 --fov 70 --frame --size 256 --quality 92 --noise-seed 0 --supersample 2 --truth reconstruct/data/example_truth
