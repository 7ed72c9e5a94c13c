#!/usr/bin/env bash
# A few minutes of configs/paper.toml on a CUDA GPU: samples per second, the time split (data,
# renderer, staging, network, critic), peak GPU memory and the projected wall time of the 400k
# schedule, then the renderer's three paths (PoCL staged, the GPU's OpenCL device, the torch
# oracle on the GPU) timed alone with each one's share of a step (benchmarks/gpu_check.py; its
# options pass through, e.g. --steps 30 --amp --renderer oracle --write).
# Installs nothing: it uses .venv if there is one, else $PYTHON or python3. Without a CUDA GPU it
# prints one line and exits 0.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -n "${PYTHON:-}" ]; then py=$PYTHON
elif [ -x .venv/bin/python ]; then py=.venv/bin/python
else py=python3
fi
exec "$py" benchmarks/gpu_check.py "$@"
