#!/usr/bin/env bash
# Installs the project into .venv and runs the main job on the bundled example.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
pip install --quiet -c constraints.txt -e '.[pocl]'
mkdir -p demo
# Render a bundled procedural material under a step-edge pattern with the online LTC renderer and
# the exact reference, side by side with the error and the pattern gradient of one pixel.
python -m ltcrender.figure --seed 7 --pattern step --size 128 --out demo/figure.png
echo "wrote demo/figure.png"
