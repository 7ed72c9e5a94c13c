#!/usr/bin/env bash
# Installs the project with its test tools into .venv and runs the default test suite.
# Usage: bash scripts/test.sh [pytest args]   (slow targets: bash scripts/test.sh -m slow / -m oclgrind)
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
# torch==2.13.0 (constraints.txt) is the CPU build; pyopencl[pocl] brings PoCL, the CPU OpenCL.
pip install --quiet -c constraints.txt -e '.[dev,pocl]'
. scripts/ensure_opencl.sh
python -m pytest -q "$@"
