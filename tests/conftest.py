"""Shared test setup: one torch thread (two threads on two cores stall torch), headless matplotlib."""

import os
import subprocess
import sys

import pytest

pytest_plugins = ["durations"]           # tests/durations.py: --record-durations and --quick

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is only needed by the learning tests
    pass


@pytest.fixture(scope="session", autouse=True)
def sb3_logs_under_pytest(tmp_path_factory):
    """Stable-Baselines3 makes a log folder ``SB3-<date>`` in the system's temp folder for every model that learns
    (nothing reads them): under pytest's own temporary folder instead, in this process and its children."""
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3_logs"))


def singlib_cli(*args, cwd=None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``singlib ARGS`` in a fresh process: its exit status, stdout and stderr (text)."""
    return subprocess.run([sys.executable, "-m", "singlib.cli", *map(str, args)], capture_output=True, text=True,
                          encoding="utf-8", cwd=cwd, timeout=timeout)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A tiny dataset (40 transitions), autoencoder (16 latent units) and RL-ES agent (1 epoch), by the CLI:
    (dataset folder, autoencoder file, agent folder). For tests of what the commands refuse or record."""
    root = tmp_path_factory.mktemp("tiny_run")
    data, ae, agent = root / "data", root / "ae.pt", root / "agent"
    for args in (("collect", "--transitions", 40, "--out", data, "--workers", 1, "--episodes-per-chunk", 4),
                 ("train-ae", "--dataset", data, "--out", ae, "--images", 40, "--epochs", 1, "--latent-dim", 16),
                 ("train", "--reward", "es", "--dataset", data, "--autoencoder", ae, "--out", agent, "--epochs", 1,
                  "--batch-size", 32, "--hidden", 16, 16, "--validation-scenes", 0)):
        run = singlib_cli(*args, "--quiet")
        assert run.returncode == 0, run.stderr[-2000:]
    return data, ae, agent


def load_experiment(name: str, folder: str = "experiments"):
    """The module of ``<folder>/<name>.py``: an experiment's, or a benchmark's with ``folder="benchmarks"`` (scripts,
    not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / folder / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
