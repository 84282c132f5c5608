"""Impossible numbers are refused up front in one line, a foreign chunk is refused by every reader, runs record
absolute paths, and a learned model is used only as the policy it was trained as."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import singlib_cli

from singlib import processes
from singlib.cli import main
from singlib.config import AutoencoderConfig, DatasetConfig, DDPGConfig, ReproductionConfig
from singlib.dataset import collect, load_dataset
from singlib.evaluation import evaluate

MEMORY_LIMIT = 6 * 2 ** 30
"""Address space of the commands whose numbers would ask for tens of GB (so a regression fails, not the machine)."""


def run_main(capsys, *args) -> tuple[int, list[str]]:
    """``singlib ARGS`` in this process: (exit status, the lines it wrote to stderr)."""
    capsys.readouterr()
    status = main([str(a) for a in args])
    return status, capsys.readouterr().err.strip().splitlines()


def limited_memory():
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


@pytest.mark.parametrize("options, named", [
    (["--epochs", 0], "--epochs must be an integer >= 1"),
    (["--actor-lr", "inf"], "--actor-lr must be a finite number > 0"),
    (["--critic-lr", "-0.1"], "--critic-lr must be a finite number > 0"),
    (["--preactivation-threshold", "nan"], "--preactivation-threshold must be a finite number >= 0"),
    (["--gamma", "1.5"], "--gamma must be a finite number >= 0 and <= 1"),
    (["--batch-size", 0], "--batch-size must be an integer >= 1"),
    (["--hidden", 64, 0], "--hidden must be an integer >= 1"),
    (["--seed", -1], "--seed must be an integer >= 0"),
])
def test_train_refuses_impossible_numbers_before_any_work(tiny_run, tmp_path, capsys, options, named):
    data, ae, _ = tiny_run
    out = tmp_path / "agent"
    status, lines = run_main(capsys, "train", "--reward", "es", "--dataset", data, "--autoencoder", ae, "--out", out,
                             "--validation-scenes", 0, "--quiet", *options)
    assert status == 2 and len(lines) == 1 and named in lines[0], lines
    assert not out.exists(), "nothing written (today's main left a config.json after --epochs 0)"


@pytest.mark.parametrize("options, named", [
    (["--epochs", 0], "--epochs must be an integer >= 1"),
    (["--images", 0], "--images must be an integer >= 32"),
    (["--lr", "nan"], "--lr must be a finite number > 0"),
    (["--val-fraction", 1], "--val-fraction must be a finite number > 0 and < 1"),
    (["--threads", -1], "--threads must be an integer >= 0"),
])
def test_train_ae_refuses_impossible_numbers(tiny_run, tmp_path, capsys, options, named):
    data, _, _ = tiny_run
    status, lines = run_main(capsys, "train-ae", "--dataset", data, "--out", tmp_path / "ae.pt", "--quiet", *options)
    assert status == 2 and len(lines) == 1 and named in lines[0], lines
    assert list(tmp_path.iterdir()) == []


def test_val_fraction_one_is_refused_by_the_config():
    with pytest.raises(ValueError, match="val_fraction"):
        AutoencoderConfig(val_fraction=1.0)


@pytest.mark.parametrize("args, named", [
    (["evaluate", "--policy", "es", "--episodes", 0], "--episodes must be an integer >= 1"),
    (["evaluate", "--policy", "es", "--workers", 0], "--workers must be an integer >= 1"),
    (["collect", "--transitions", 0, "--out", "{tmp}/d"], "--transitions must be an integer >= 1"),
    (["collect", "--transitions", 10, "--episodes-per-chunk", 0, "--out", "{tmp}/d"], "--episodes-per-chunk"),
    (["bench", "--resets", 0], "--resets must be an integer >= 1"),
    (["demo", "--episodes", 0, "--out", "{tmp}/demo"], "--episodes must be an integer >= 1"),
    (["reproduce", "--quick", "--quick-episodes", 0, "--out", "{tmp}/r"], "--quick-episodes must be"),
    (["reproduce", "--seeds", 1, 1, "--out", "{tmp}/r"], "--seeds names a value twice"),
])
def test_other_commands_refuse_impossible_numbers(tmp_path, capsys, args, named):
    """In this process: only numbers that cost nothing if a regression let them through (the huge counts are
    tested in a memory-limited process below)."""
    status, lines = run_main(capsys, *[str(a).replace("{tmp}", str(tmp_path)) for a in args])
    assert status == 2 and len(lines) == 1 and named in lines[0], lines
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_AS is POSIX")
@pytest.mark.parametrize("what", ["episodes", "validation-scenes"])
def test_counts_beyond_memory_are_one_line_not_a_memory_error_or_the_oom_killer(tiny_run, tmp_path, what):
    """Today's main: a numpy MemoryError traceback (evaluate), or the OOM killer (train); here with the address
    space limited to 6 GB, so that a regression fails quickly instead of taking the machine's memory."""
    data, ae, _ = tiny_run
    args = (["evaluate", "--policy", "es", "--episodes", 1_000_000_000, "--workers", 1, "--quiet"]
            if what == "episodes" else
            ["train", "--reward", "es", "--dataset", data, "--autoencoder", ae, "--out", tmp_path / "agent",
             "--validation-scenes", 1_000_000_000, "--epochs", 1, "--hidden", 16, 16, "--quiet"])
    run = subprocess.run([sys.executable, "-m", "singlib.cli", *map(str, args)], capture_output=True, text=True,
                         encoding="utf-8", preexec_fn=limited_memory, timeout=600)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and f"--{what} must be" in lines[0], run.stderr[-2000:]


def test_a_count_that_fits_the_range_but_not_the_memory_is_refused(capsys, monkeypatch):
    import singlib.config

    monkeypatch.setattr(singlib.config, "available_memory", lambda: 100_000_000)     # 100 MB
    status, lines = run_main(capsys, "evaluate", "--policy", "es", "--episodes", 500_000)
    assert status == 2 and len(lines) == 1 and "needs about 1.0 GB of memory" in lines[0], lines


@pytest.mark.parametrize("command", [
    ["train", "--reward", "es", "--dataset", "D", "--autoencoder", "ae.pt", "--out", "A"],
    ["train-all", "--rewards", "es", "les", "--seeds", "0", "1", "--dataset", "D", "--autoencoder", "ae.pt",
     "--out", "A"]])
def test_a_config_whose_fields_each_fit_but_together_do_not_is_refused(capsys, monkeypatch, tmp_path, command):
    """Each field in its range (widths <= 8192, batch <= 65 536), together ~120 GB an agent: refused in one line
    before anything is read or written (the dataset and autoencoder named here do not exist). ``reproduce`` has no
    such options: its schedules are the named presets."""
    import singlib.config

    monkeypatch.setattr(singlib.config, "available_memory", lambda: 8_000_000_000)     # an 8 GB laptop
    monkeypatch.chdir(tmp_path)
    status, lines = run_main(capsys, *command, "--hidden", *["8192"] * 8, "--batch-size", "65536")
    assert status == 2 and len(lines) == 1 and "GB of memory" in lines[0] and "8.0 GB available" in lines[0], lines
    assert not list(tmp_path.iterdir()), "nothing written"
    # the defaults fit: the check lets them through to the next step (here: the missing dataset)
    status, lines = run_main(capsys, *command)
    assert not any("GB of memory" in line for line in lines), lines


def test_the_training_memory_estimate_grows_with_agents_layers_and_batch():
    from singlib.config import DDPGConfig, training_memory_bytes

    base = training_memory_bytes(DDPGConfig())
    assert 10e6 < base < 60e6                         # measured ~31 MB (benchmarks/bench_training_memory.py)
    assert training_memory_bytes(DDPGConfig(), agents=9) == 9 * base
    assert training_memory_bytes(DDPGConfig(hidden=(1024, 1024, 1024))) > 3 * base
    assert training_memory_bytes(DDPGConfig(batch_size=4096)) > 2 * base


def test_memory_error_is_one_line(capsys, monkeypatch):
    import singlib.cli

    def out_of_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(singlib.cli, "_bench", out_of_memory)
    status, lines = run_main(capsys, "bench", "--resets", 1, "--pushes", 1, "--quiet")
    assert status == 1 and len(lines) == 1 and "out of memory" in lines[0], lines


@pytest.mark.parametrize("option", [["--seeds", 0, 0], ["--rewards", "es", "es"]])
def test_train_all_refuses_a_seed_or_reward_twice(tiny_run, tmp_path, capsys, option):
    data, ae, _ = tiny_run
    status, lines = run_main(capsys, "train-all", "--dataset", data, "--autoencoder", ae, "--out", tmp_path / "all",
                             "--epochs", 1, "--hidden", 16, 16, "--validation-scenes", 0, "--workers", 1, "--quiet",
                             *option)            # small numbers: today's main trains instead of refusing
    assert status == 2 and len(lines) == 1 and "names a value twice" in lines[0], lines
    assert not (tmp_path / "all").exists()


def test_configs_carry_their_ranges():
    for config_class, field, bad in ((DDPGConfig, "epochs", 0), (DDPGConfig, "actor_lr", math.inf),
                                     (DDPGConfig, "preactivation_threshold", math.nan),
                                     (AutoencoderConfig, "epochs", 0), (AutoencoderConfig, "images", 0),
                                     (DatasetConfig, "transitions", 0), (ReproductionConfig, "episodes", 10 ** 9)):
        assert config_class.field_range(field) is not None
        with pytest.raises(ValueError, match=field):
            config_class(**{field: bad})
    with pytest.raises(ValueError, match="seeds must name each value once"):
        ReproductionConfig(seeds=(0, 0))
    assert "Valid: an integer >= 1" in DDPGConfig.describe()


# --- workers capped at the cores --------------------------------------------------------------------------------

def test_evaluate_uses_at_most_the_cores_with_a_note(monkeypatch, capsys):
    monkeypatch.setattr(processes, "usable_cores", lambda: 1)
    results = evaluate("es", episodes=2, workers=3, progress=False)
    assert results["workers"] == 1
    assert "note: 3 worker processes asked for, this machine has 1 core(s): using 1" in capsys.readouterr().err


def test_cap_workers():
    cores = processes.usable_cores()
    assert processes.cap_workers(1) == 1 and processes.cap_workers(cores + 5) == cores
    with pytest.raises(ValueError):
        processes.cap_workers(0)


# --- a foreign chunk: refused by every reader -------------------------------------------------------------------

@pytest.mark.parametrize("command", ["train-ae", "train"])
def test_readers_refuse_a_chunk_of_another_collection(tiny_run, tmp_path, command):
    data, ae, _ = tiny_run
    folder = tmp_path / "data"
    shutil.copytree(data, folder)
    other = tmp_path / "other"
    collect(20, other, seed=7, workers=1, episodes_per_chunk=4, progress=False)
    for name in ("chunk_00000.npz", "chunk_00000.npz.sha256"):
        shutil.copyfile(other / name, folder / name)
    with pytest.raises(ValueError, match="does not belong to this dataset"):
        load_dataset(folder)
    args = (["train-ae", "--dataset", folder, "--out", tmp_path / "ae.pt", "--images", 40, "--epochs", 1,
             "--latent-dim", 8] if command == "train-ae" else
            ["train", "--reward", "es", "--dataset", folder, "--autoencoder", ae, "--out", tmp_path / "agent",
             "--epochs", 1, "--hidden", 16, 16, "--validation-scenes", 0])
    run = singlib_cli(*args, "--quiet")
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "chunk_00000.npz was collected with other settings: seed 7" \
        in lines[0], run.stderr[-2000:]


# --- paths and the policy a model was trained as -------------------------------------------------------------

def test_a_run_records_absolute_paths_and_evaluate_takes_the_autoencoder(tiny_run, tmp_path):
    data, ae, _ = tiny_run
    work = tmp_path / "work"
    work.mkdir()
    relative_ae = os.path.relpath(ae, work)
    run = singlib_cli("train", "--reward", "es", "--dataset", os.path.relpath(data, work), "--autoencoder", relative_ae,
                      "--out", "agent", "--epochs", 1, "--hidden", 16, 16, "--validation-scenes", 0, "--quiet",
                      cwd=work)
    assert run.returncode == 0, run.stderr[-2000:]
    report = json.loads((work / "agent" / "report.json").read_text(encoding="utf-8"))
    assert Path(report["autoencoder_path"]).is_absolute() and Path(report["autoencoder_path"]) == Path(ae).resolve()
    assert Path(report["dataset"]).is_absolute()
    # From another folder, the recorded absolute path still finds the autoencoder ...
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    actor = work / "agent" / "actor.pt"
    ok = singlib_cli("evaluate", "--policy", "rl-es", "--model", actor, "--episodes", 1, "--workers", 1, "--quiet",
                     cwd=elsewhere)
    assert ok.returncode == 0, ok.stderr[-2000:]
    # ... and when it has moved, the advice given works: --autoencoder
    moved = tmp_path / "moved_ae.pt"
    shutil.copyfile(ae, moved)
    shutil.copyfile(f"{ae}.sha256", f"{moved}.sha256")
    hidden = Path(f"{ae}.away")
    os.replace(ae, hidden)
    try:
        refused = singlib_cli("evaluate", "--policy", "rl-es", "--model", actor, "--episodes", 1, "--workers", 1,
                              "--quiet", cwd=elsewhere)
        assert refused.returncode == 2 and "--autoencoder FILE" in refused.stderr, refused.stderr[-2000:]
        given = singlib_cli("evaluate", "--policy", "rl-es", "--model", actor, "--autoencoder", moved,
                            "--episodes", 1, "--workers", 1, "--quiet", cwd=elsewhere)
        assert given.returncode == 0, given.stderr[-2000:]
    finally:
        os.replace(hidden, ae)


def test_a_model_is_refused_as_another_policy_than_it_was_trained_as(tiny_run, capsys):
    _, _, agent = tiny_run                                   # trained with the ES reward: rl-es
    status, lines = run_main(capsys, "evaluate", "--policy", "rl-les", "--model", agent / "actor.pt", "--episodes", 1,
                             "--workers", 1, "--quiet")
    assert status == 2 and len(lines) == 1 and "trained as rl-es" in lines[0] and "--policy rl-es" in lines[0], lines


def test_an_actor_is_not_shipped_as_another_policy(tiny_run, tmp_path):
    from singlib.agents import ship_models

    _, ae, agent = tiny_run
    with pytest.raises(ValueError, match="trained as rl-es, not as rl-les"):
        ship_models(ae, {"rl-les": agent / "actor.pt"}, model_dir=tmp_path / "models")
    assert not (tmp_path / "models").exists(), "nothing shipped"
