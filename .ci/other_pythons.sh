#!/usr/bin/env bash
# CI, beside the full suite on the main Python: the torch-free part of the suite on the lowest and the highest
# Python that pyproject.toml declares and this machine has (pyenv), so `requires-python` stays true.
# The lowest gets ipywidgets 7.7.1 (what Colab ships), the highest the newest ipywidgets, so the explorer's Python
# side is tested on both majors. torch is left out on purpose: a CUDA build of several GB per Python is the only
# torch the public index has for these Pythons on Linux; the world, the heuristics, the env and the widgets do not
# import it (tests/test_portability.py checks that).
set -euo pipefail
cd "$(dirname "$0")/.."
TESTS=(tests/test_env.py tests/test_heuristics.py tests/test_geometry.py tests/test_scene.py tests/test_observation.py
       tests/test_rewards.py tests/test_config.py tests/test_physics.py tests/test_widgets.py tests/test_without_torch.py)
# The dependencies pyproject.toml declares, less torch (read with the main Python: 3.10 has no tomllib).
mapfile -t DEPS < <(python3 -c '
import tomllib
for dep in tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]:
    if not dep.startswith("torch"):
        print(dep)')
pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}"
for spec in "3.10:ipywidgets==7.7.1" "3.13:ipywidgets>=8"; do
  minor="${spec%%:*}"; widgets="${spec#*:}"
  python="$(ls -d "$pyenv_root"/versions/"$minor".*/bin/python 2>/dev/null | sort -V | tail -1 || true)"
  if [ -z "$python" ]; then
    echo "[other-pythons] no Python $minor under $pyenv_root: skipped" >&2
    continue
  fi
  venv="$(mktemp -d)/venv"
  echo "[other-pythons] $("$python" --version) with $widgets in $venv"
  "$python" -m venv "$venv"
  "$venv/bin/pip" install --progress-bar off -q "${DEPS[@]}" "$widgets" "pytest>=7" "hypothesis>=6.80"
  "$venv/bin/pip" install --progress-bar off -q --no-deps -e .
  OMP_NUM_THREADS=1 PYTHONHASHSEED=0 "$venv/bin/python" -m pytest -q -p no:cacheprovider "${TESTS[@]}"
  rm -rf "$(dirname "$venv")"
done
