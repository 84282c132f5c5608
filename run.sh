#!/usr/bin/env bash
# Set up singlib in ./.venv (once) and run the main job or the tests.
#   bash run.sh        - the main job: the quick reproduction (every figure and results.md) into out/reproduce
#   bash run.sh test   - the tests (unit, property, integration) and the notebooks under nbval
#   bash run.sh test quick - the quick tier: every module, the tests under a second (tests/durations.py)
#   bash run.sh demo   - pictures of random and heuristic pushes in out/
#   bash run.sh lab    - the course: JupyterLab on the notebooks (more arguments go to JupyterLab)
#   bash run.sh docs   - the site (the course, the docs pages, the API reference) in out/site
set -euo pipefail
cd "$(dirname "$0")"
task="${1:-main}"
venv="${SINGLIB_VENV:-.venv}"

python="${PYTHON:-python3}"
done_mark="$venv/.singlib-setup-done"       # written last: a venv without it is half-built (an interrupted set-up)

install_torch() {
  # PyTorch first, the CPU build wherever we can get it: on Linux the public index serves a CUDA build of several GB.
  local spec="${SINGLIB_TORCH:-torch>=2.4}" cpu_index="https://download.pytorch.org/whl/cpu"
  if "$venv/bin/python" -c "import torch" 2>/dev/null; then
    echo "[run.sh] 3/4 PyTorch $("$venv/bin/python" -c 'import torch; print(torch.__version__)') is already installed"
  elif [ "$(uname -s)" = Linux ] && "$venv/bin/python" -c "import urllib.request as u; u.urlopen('$cpu_index/torch/', timeout=5)" 2>/dev/null; then
    echo "[run.sh] 3/4 installing PyTorch's CPU build from $cpu_index (about 200 MB: a few minutes)"
    "$venv/bin/pip" install --progress-bar on --index-url "$cpu_index" "$spec"
  elif "$venv/bin/pip" install --progress-bar on --no-index --no-deps "$spec" 2>/dev/null; then
    # A wheel of torch in pip's --find-links folders (a wheelhouse, or this machine's CPU build): torch from there,
    # then what it needs from the index (torch itself is then satisfied and kept).
    "$venv/bin/pip" install --progress-bar on "$spec"
    echo "[run.sh] 3/4 PyTorch's CPU index is not reachable; installed PyTorch from pip's local wheels:" \
         "$("$venv/bin/python" -c 'import torch; print(torch.__version__)')"
  else
    echo "[run.sh] 3/4 PyTorch's CPU index is not reachable: installing PyTorch from the default index" \
         "(on Linux a CUDA build, several GB; macOS and Windows get CPU builds)"
    "$venv/bin/pip" install --progress-bar on "$spec"
  fi
}

if [ ! -f "$done_mark" ] && "$venv/bin/python" -c "import torch, singlib, pytest, nbval" 2>/dev/null; then
  touch "$done_mark"                        # a complete venv from before the mark existed
fi
if [ ! -f "$done_mark" ]; then
  # First run only (or a set-up that was interrupted: it starts again). pip shows what it downloads and installs.
  if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
    echo "[run.sh] singlib needs Python 3.10 or newer; $python is $("$python" --version 2>&1 || echo missing)." \
         "Set PYTHON=/path/to/python3.x and run again." >&2
    exit 2
  fi
  if [ -e "$venv" ]; then
    echo "[run.sh] $venv is half-built (an earlier set-up stopped): building it again"
    rm -rf "$venv"
  fi
  echo "[run.sh] 1/4 creating the virtual environment $venv with $("$python" --version)"
  "$python" -m venv "$venv"
  echo "[run.sh] 2/4 upgrading pip"
  "$venv/bin/pip" install --progress-bar on --upgrade pip
  install_torch
  echo "[run.sh] 4/4 installing singlib and its development tools (Jupyter, pytest, ...)"
  "$venv/bin/pip" install --progress-bar on -e ".[dev]"
  touch "$done_mark"
  echo "[run.sh] set up in $venv"
fi
export OMP_NUM_THREADS=1          # two torch threads on two cores stall 10-40x
export PYTHONHASHSEED=0
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
export MPLCONFIGDIR="$tmp/mpl" IPYTHONDIR="$tmp/ipython" JUPYTER_RUNTIME_DIR="$tmp/jupyter"

case "$task" in
  main)
    "$venv/bin/singlib" reproduce --quick --out out/reproduce
    ;;
  demo)
    "$venv/bin/singlib" demo --policy random --out out
    "$venv/bin/singlib" demo --policy es --out out
    ;;
  test)
    if [ -n "${CI:-}" ]; then
      export SINGLIB_FAST=1
      # CI also runs the optional extras' tests (skipped where they are missing): the Ray backend's (~30 s to
      # install, ~25 s to run) and the Minari export's.
      if ! "$venv/bin/python" -c "import ray, minari" 2>/dev/null; then
        echo "[run.sh] installing the cluster (Ray) and minari extras for their tests"
        "$venv/bin/pip" install --progress-bar on -e ".[cluster,minari]"
      fi
    fi
    if [ "${2:-}" = quick ]; then
      # The edit-test loop: the tests that took at most a second when tests/durations.json was recorded, no notebook.
      "$venv/bin/python" -m pytest -q tests --quick -p no:cacheprovider
      exit
    fi
    "$venv/bin/python" -m pytest -q tests notebooks --nbval-lax --nbval-current-env -p no:cacheprovider
    ;;
  lab)
    # The course: JupyterLab on notebooks/ (a browser tab opens where one can; otherwise open the URL it prints).
    # Further arguments go to JupyterLab, e.g. bash run.sh lab --no-browser --port 8890. Ctrl-C stops it.
    lab_args=(--ServerApp.root_dir=notebooks)
    if [ "$(id -u)" = 0 ]; then
      # Containers, Colab-like VMs and CI run as root; Jupyter refuses root unless told.
      echo "[run.sh] running as root: starting JupyterLab with --allow-root"
      lab_args+=(--allow-root)
    fi
    "$venv/bin/python" -m jupyterlab "${lab_args[@]}" "${@:2}"
    ;;
  docs)
    if ! "$venv/bin/python" -c "import sphinx, myst_nb, sphinx_book_theme" 2>/dev/null; then
      echo "[run.sh] installing the site's packages (the docs extra: Sphinx, MyST-NB, the book theme)"
      "$venv/bin/pip" install --progress-bar on -e ".[docs]"
    fi
    # The notebooks are rendered with their stored outputs, never executed. CI's stricter build: .ci/docs.sh.
    "$venv/bin/python" -m sphinx -b html -q -c docs -d out/.doctrees . out/site
    echo "[run.sh] the site is in out/site: open out/site/index.html"
    ;;
  *)
    echo "usage: bash run.sh [main|test|demo|lab|docs]" >&2
    exit 2
    ;;
esac
