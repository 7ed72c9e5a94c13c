#!/usr/bin/env bash
# Installs the project into .venv and runs the main job on the bundled example: svbrdf-run on a
# photo of a capture (simulated by the exact renderer, 8-bit sRGB JPEG with EXIF focal length).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
pip install --quiet -c constraints.txt -e '.[pocl]'
. scripts/ensure_opencl.sh
svbrdf-run reconstruct/data/example_photo.jpg --out demo/example
echo "open demo/example/summary.png (maps, re-render and relit views of the bundled example)"
