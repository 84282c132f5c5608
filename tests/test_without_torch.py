"""The CLI's start, the course commands and the world's notebooks need no torch (issue: a machine where only a
multi-GB CUDA build of torch resolves); a command that needs it says so in one line.

Each check runs in a fresh interpreter where ``import torch`` fails as on a machine without it (a finder first on
``sys.meta_path`` raises ModuleNotFoundError; ``sys.modules["torch"] = None`` would not do: SciPy then looks for
``torch.Tensor``); .ci/other_pythons.sh also runs this file in venvs that have no torch at all.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

WITHOUT_TORCH = """
import sys

class NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "torch":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)

sys.meta_path.insert(0, NoTorch())
"""


def run_without_torch(code: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", WITHOUT_TORCH + code], capture_output=True, text=True,
                          encoding="utf-8", cwd=cwd, timeout=300)


def singlib_without_torch(*args, cwd=None) -> subprocess.CompletedProcess:
    return run_without_torch(f"from singlib.cli import main; sys.exit(main({[str(a) for a in args]!r}))", cwd=cwd)


def test_the_blocker_blocks():
    run = run_without_torch("import torch")
    assert run.returncode == 1 and "ModuleNotFoundError" in run.stderr


@pytest.mark.parametrize("args", [["--help"], ["config"], ["train", "--help"], ["reproduce", "--help"]])
def test_help_and_config_start_without_torch(args):
    run = singlib_without_torch(*args)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip()


def test_the_course_command_runs_without_torch(tmp_path):
    run = singlib_without_torch("course", tmp_path / "my course")
    assert run.returncode == 0, run.stderr[-2000:]
    assert (tmp_path / "my course" / "01_the_world.ipynb").is_file() and "jupyter lab" in run.stdout


def test_a_world_command_runs_without_torch(tmp_path):
    run = singlib_without_torch("evaluate", "--policy", "es", "--episodes", 1, "--workers", 1, "--quiet",
                                "--out", tmp_path / "es.json")
    assert run.returncode == 0, run.stderr[-2000:]


def test_a_command_that_needs_torch_says_so_in_one_line(tmp_path):
    run = singlib_without_torch("evaluate", "--policy", "rl", "--episodes", 1, "--workers", 1, "--quiet")
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 1 and len(lines) == 1 and "needs torch, which is not installed" in lines[0], run.stderr


def test_the_modules_of_the_world_and_the_course_import_without_torch():
    """What notebooks 01-04 import (the world, the maps, the figures, the explorer, the exercises) and what the
    CLI reads its names from."""
    modules = ["singlib", "singlib.env", "singlib.heuristics", "singlib.figures", "singlib.widgets",
               "singlib.exercises", "singlib.agents", "singlib.evaluation", "singlib.course", "singlib.cli",
               "singlib.minari_export", "singlib.grading"]
    run = run_without_torch("import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in modules)
                            + "print('torch' in sys.modules)")
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip() == "False"
