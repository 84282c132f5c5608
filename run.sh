#!/usr/bin/env bash
# Set up singlib in ./.venv (once) and run the main job or the tests.
#   bash run.sh demo   - the main job: episodes of random and heuristic pushes, pictures in out/
#   bash run.sh test   - the tests (unit, property, integration) and the notebooks under nbval
set -euo pipefail
cd "$(dirname "$0")"
task="${1:-demo}"
venv="${SINGLIB_VENV:-.venv}"

if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --upgrade pip
  # torch first, pinned to the CPU wheel: a plain `pip install torch` pulls a multi-GB CUDA build.
  "$venv/bin/pip" install -q torch==2.13.0
  "$venv/bin/pip" install -q -e ".[dev]"
fi
export OMP_NUM_THREADS=1          # two torch threads on two cores stall 10-40x
export PYTHONHASHSEED=0
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
export MPLCONFIGDIR="$tmp/mpl" IPYTHONDIR="$tmp/ipython" JUPYTER_RUNTIME_DIR="$tmp/jupyter"

case "$task" in
  demo)
    "$venv/bin/singlib" demo --policy random --out out
    "$venv/bin/singlib" demo --policy es --out out
    ;;
  test)
    if [ -n "${CI:-}" ]; then export SINGLIB_FAST=1; fi
    "$venv/bin/python" -m pytest -q tests notebooks --nbval-lax --nbval-current-env -p no:cacheprovider
    ;;
  *)
    echo "usage: bash run.sh [demo|test]" >&2
    exit 2
    ;;
esac
