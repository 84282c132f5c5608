#!/usr/bin/env bash
# CI, beside the full suite on the main Python: the torch-free part of the suite on the lowest and the highest
# Python that pyproject.toml declares and this machine has (pyenv), so `requires-python` stays true.
# The lowest gets ipywidgets 7.7.1 (what Colab ships), the highest the newest ipywidgets, so the explorer's Python
# side is tested on both majors. torch is left out on purpose: a CUDA build of several GB per Python is the only
# torch the public index has for these Pythons on Linux; the world, the heuristics, the env and the widgets do not
# import it (tests/test_portability.py checks that).
#   bash .ci/other_pythons.sh              set up both venvs in a temporary folder, run the tests, remove them
#   bash .ci/other_pythons.sh setup DIR    only make the venvs (DIR/3.10, DIR/3.13) with the dependencies; this
#                                          writes nothing into the checkout, so .ci/run does it beside the main suite
#   bash .ci/other_pythons.sh test DIR     install singlib into DIR's venvs (editable) and run the tests
set -euo pipefail
cd "$(dirname "$0")/.."
TESTS=(tests/test_env.py tests/test_heuristics.py tests/test_geometry.py tests/test_scene.py tests/test_observation.py
       tests/test_rewards.py tests/test_config.py tests/test_physics.py tests/test_widgets.py tests/test_without_torch.py)
SPECS=("3.10:ipywidgets==7.7.1" "3.13:ipywidgets>=8")
pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"

newest_python() {  # the newest pyenv Python of a minor version, or nothing
  ls -d "$pyenv_root"/versions/"$1".*/bin/python 2>/dev/null | sort -V | tail -1 || true
}

setup() {  # DIR: a venv for each Python, with singlib's dependencies less torch, its ipywidgets, pytest and hypothesis
  local folder="$1" spec minor widgets python deps
  # The dependencies pyproject.toml declares, less torch (read with the main Python: 3.10 has no tomllib).
  mapfile -t deps < <(python3 -c '
import tomllib
for dep in tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]:
    if not dep.startswith("torch"):
        print(dep)')
  for spec in "${SPECS[@]}"; do
    minor="${spec%%:*}"; widgets="${spec#*:}"
    python="$(newest_python "$minor")"
    if [ -z "$python" ]; then
      echo "[other-pythons] no Python $minor under $pyenv_root: skipped" >&2
      continue
    fi
    echo "[other-pythons] $("$python" --version) with $widgets in $folder/$minor"
    "$python" -m venv "$folder/$minor"
    "$folder/$minor/bin/pip" install --progress-bar off -q "${deps[@]}" "$widgets" "pytest>=7" "hypothesis>=6.80"
  done
}

run_tests() {  # DIR: singlib (editable, without dependencies) into each venv of setup, then the torch-free tests
  local folder="$1" spec minor
  for spec in "${SPECS[@]}"; do
    minor="${spec%%:*}"
    if [ -z "$(newest_python "$minor")" ]; then
      echo "[other-pythons] no Python $minor under $pyenv_root: skipped" >&2
      continue
    fi
    echo "[other-pythons] testing on $("$folder/$minor/bin/python" --version)"
    "$folder/$minor/bin/pip" install --progress-bar off -q --no-deps -e .
    OMP_NUM_THREADS=1 PYTHONHASHSEED=0 "$folder/$minor/bin/python" -m pytest -q -p no:cacheprovider "${TESTS[@]}"
  done
}

case "${1:-all}" in
  setup) setup "$2" ;;
  test) run_tests "$2" ;;
  all)
    folder="$(mktemp -d)"
    trap 'rm -rf "$folder"' EXIT
    setup "$folder"
    run_tests "$folder"
    ;;
  *)
    echo "usage: bash .ci/other_pythons.sh [setup DIR | test DIR]" >&2
    exit 2
    ;;
esac
