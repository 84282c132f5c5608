#!/usr/bin/env bash
# CI: run the env's tests on the oldest Gymnasium that pyproject.toml allows (the "gymnasium>=X" bound),
# in a fresh virtual environment of its own, with the optional video and Stable-Baselines3 extras.
#   bash .ci/gymnasium_floor.sh [python]            set up a venv in a temporary folder, run the tests, remove it
#                                                    (default python3; about 2-3 minutes)
#   bash .ci/gymnasium_floor.sh setup VENV [python]  only make VENV with torch and every dependency of singlib and
#                                                    its extras; this writes nothing into the checkout, so .ci/run
#                                                    does it beside the main suite
#   bash .ci/gymnasium_floor.sh test VENV            install singlib into VENV (editable) and run the tests
set -euo pipefail
cd "$(dirname "$0")/.."
FLOOR="$(sed -n 's/^ *"gymnasium>=\([0-9.]*\)".*/\1/p' pyproject.toml)"
if [ -z "$FLOOR" ]; then
  echo "gymnasium_floor.sh: no \"gymnasium>=X\" bound found in pyproject.toml" >&2
  exit 2
fi

setup() {  # VENV PYTHON
  local venv="$1" python="$2" deps
  # What `pip install -e ".[video,sb3]"` would install, less torch and singlib itself (which `test` installs):
  # pyproject.toml's dependencies and those two extras (read with the main Python, which has tomllib).
  mapfile -t deps < <(python3 -c '
import tomllib
project = tomllib.load(open("pyproject.toml", "rb"))["project"]
extras = project["optional-dependencies"]
for dep in project["dependencies"] + extras["video"] + extras["sb3"]:
    if not dep.startswith("torch"):
        print(dep)')
  "$python" -m venv "$venv"
  # torch first, on its own, as run.sh does: a CPU wheel from pip's local wheels where there is one, else the index.
  "$venv/bin/pip" install -q --no-index --no-deps "torch>=2.4" 2>/dev/null || true
  "$venv/bin/pip" install -q "torch>=2.4"
  "$venv/bin/pip" install -q "${deps[@]}" "gymnasium==$FLOOR" pytest hypothesis
}

run_tests() {  # VENV
  local venv="$1"
  "$venv/bin/pip" install -q --no-deps -e .
  "$venv/bin/pip" check                     # singlib's dependencies are all there, at versions it admits
  "$venv/bin/python" -c "import gymnasium; assert gymnasium.__version__ == '$FLOOR', gymnasium.__version__; \
print('gymnasium', gymnasium.__version__)"
  OMP_NUM_THREADS=1 PYTHONHASHSEED=0 "$venv/bin/python" -m pytest -q -p no:cacheprovider \
    tests/test_env.py tests/test_wrappers.py tests/test_rewards.py tests/test_recording.py tests/test_docs.py
}

case "${1:-}" in
  setup) setup "$2" "${3:-python3}" ;;
  test) run_tests "$2" ;;
  *)
    folder="$(mktemp -d)"
    trap 'rm -rf "$folder"' EXIT
    setup "$folder/venv" "${1:-python3}"
    run_tests "$folder/venv"
    ;;
esac
