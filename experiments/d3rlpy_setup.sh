#!/usr/bin/env bash
# Build the virtual environment of experiments/d3rlpy_baselines.py: d3rlpy with the versions it pins, and singlib.
#   bash experiments/d3rlpy_setup.sh [VENV]      (default VENV: .venv-d3rlpy, beside run.sh's .venv)
#
# d3rlpy 2.8.1 pins gymnasium==1.0.0 and needs gym>=0.26 (the old Gym, which it imports for its env wrappers).
# The project's own venv follows the newest gymnasium, so d3rlpy gets a venv of its own; singlib is installed into
# it from this checkout (editable) and checked there, on gymnasium 1.0.0, before anything trains.
# PyTorch: the CPU build, as run.sh installs it (PyTorch's CPU index where reachable, else a local wheel in pip's
# --find-links folders, else the default index). Set SINGLIB_TORCH to another requirement to change it.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-.venv-d3rlpy}"
python="${PYTHON:-python3}"
D3RLPY="d3rlpy==2.8.1"
GYMNASIUM="gymnasium==1.0.0"     # d3rlpy 2.8.1's own pin: an other version makes pip refuse d3rlpy
GYM="gym==0.26.2"                # d3rlpy needs gym>=0.26; 0.26.2 is the last release
MINARI="minari[hdf5]>=0.5.4"     # d3rlpy.datasets.get_minari reads singlib's Minari export (tests/test_d3rlpy.py)
torch_spec="${SINGLIB_TORCH:-torch>=2.5}"   # d3rlpy 2.8.1 needs torch>=2.5, singlib >=2.4

if [ ! -x "$venv/bin/python" ]; then
  echo "[d3rlpy_setup] creating $venv with $("$python" --version)"
  "$python" -m venv "$venv"
fi
pip=("$venv/bin/pip" install --progress-bar off)
if "$venv/bin/python" -c "import torch" 2>/dev/null; then
  echo "[d3rlpy_setup] PyTorch $("$venv/bin/python" -c 'import torch; print(torch.__version__)') is already there"
elif [ "$(uname -s)" = Linux ] && "$venv/bin/python" -c \
    "import urllib.request as u; u.urlopen('https://download.pytorch.org/whl/cpu/torch/', timeout=5)" 2>/dev/null; then
  "${pip[@]}" --index-url https://download.pytorch.org/whl/cpu "$torch_spec"
elif "${pip[@]}" --no-index --no-deps "$torch_spec" 2>/dev/null; then
  "${pip[@]}" "$torch_spec"                 # torch's own dependencies, torch itself kept
else
  "${pip[@]}" "$torch_spec"
fi
# Everything in one resolution, so pip checks d3rlpy's pins against singlib's bounds (gymnasium>=0.29.1, torch>=2.4).
"${pip[@]}" "$D3RLPY" "$GYMNASIUM" "$GYM" "$MINARI" "pytest>=7" "hypothesis>=6.80" "psutil>=5.9" -e .   # pytest: tests/test_d3rlpy.py
"$venv/bin/python" - <<'EOF'
import d3rlpy, gymnasium, numpy, torch
import singlib
from singlib.agents import make_policy
env = gymnasium.make(singlib.ENV_ID)
observation, info = env.reset(seed=3)
policy = make_policy("es")
ended = False
while not ended:
    observation, reward, terminated, truncated, info = env.step(policy.act(info["visual_state"], info))
    ended = terminated or truncated
print(f"[d3rlpy_setup] d3rlpy {d3rlpy.__version__}, gymnasium {gymnasium.__version__}, numpy {numpy.__version__}, "
      f"torch {torch.__version__}: singlib's env ran an ES episode ({info['terminal']} after {info['pushes']} pushes)")
EOF
echo "[d3rlpy_setup] ready: $venv/bin/python experiments/d3rlpy_baselines.py --help"
