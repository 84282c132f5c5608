"""Output locations are checked before the work starts, and every OSError is one line naming the path."""

import functools
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from singlib import cli, reproduce, training
from singlib.files import OutputLocationError, check_writable, describe_os_error
from singlib.training import train_agent, train_autoencoder_on_dataset

NOBODY = 65534

linux_proc = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")
posix_users = pytest.mark.skipif(sys.platform == "win32", reason="POSIX users and permission bits")


def run_cli(*args, as_nobody: bool = False) -> subprocess.CompletedProcess:
    """``singlib ARGS`` in a subprocess; as_nobody: without root's privileges (root writes into read-only
    folders), so that a read-only folder really is one."""
    def drop_privileges():
        os.setgid(NOBODY)
        os.setuid(NOBODY)

    preexec = drop_privileges if as_nobody and os.geteuid() == 0 else None
    return subprocess.run([sys.executable, "-m", "singlib.cli", *map(str, args)], capture_output=True, text=True,
                          preexec_fn=preexec)


def one_clear_line(run: subprocess.CompletedProcess, *names):
    assert run.returncode != 0
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr and "[Errno" not in run.stderr, run.stderr[-3000:]
    for name in names:
        assert str(name) in lines[0], (name, lines[0])


@pytest.fixture
def no_work(monkeypatch):
    """Replace every command's work by a recorder: a refused output location must stop before it."""
    calls = []
    # The world's commands are imported into cli; the learning commands import theirs when they run (torch-free
    # start), so they are replaced where they are looked up then.
    work = {cli: ("evaluate", "collect", "run_demo"),
            training: ("train_autoencoder_on_dataset", "train_agent", "train_many"),
            reproduce: ("reproduce",)}
    for module, names in work.items():
        for name in names:
            recorder = functools.wraps(getattr(module, name))(lambda *a, _name=name, **k: calls.append(_name))
            monkeypatch.setattr(module, name, recorder)  # wraps: the parser reads the library's defaults
    return calls


@pytest.mark.parametrize("argv", [
    ["evaluate", "--policy", "es", "--out"],
    ["train-ae", "--dataset", "data", "--out"],
    ["collect", "--transitions", "10", "--out"],
    ["train", "--reward", "es", "--dataset", "d", "--autoencoder", "a.pt", "--out"],
    ["train-all", "--dataset", "d", "--autoencoder", "a.pt", "--out"],
    ["reproduce", "--quick", "--out"],
])
def test_an_output_under_a_regular_file_is_refused_before_any_work(tmp_path, no_work, capsys, argv):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder", encoding="utf-8")
    target = blocker / "out.json"
    assert cli.main([*argv, str(target)]) == 1
    err = capsys.readouterr().err.strip()
    assert no_work == [], "the work started before the output location was checked"
    assert err.count("\n") == 0 and str(target) in err and "not a folder" in err, err


def test_an_existing_file_as_a_folder_and_a_folder_as_a_file_are_refused(tmp_path, no_work, capsys):
    existing = tmp_path / "existing"
    existing.write_text("x", encoding="utf-8")
    assert cli.main(["collect", "--transitions", "10", "--out", str(existing)]) == 1
    assert "it is a file, not a folder" in capsys.readouterr().err
    assert cli.main(["evaluate", "--policy", "es", "--out", str(tmp_path)]) == 1
    assert "it is a folder" in capsys.readouterr().err
    assert no_work == []


def test_collect_into_an_existing_file_is_one_line(tmp_path):
    existing = tmp_path / "existing"
    existing.write_text("x", encoding="utf-8")
    one_clear_line(run_cli("collect", "--transitions", 5, "--out", existing, "--workers", 1), existing)


@linux_proc
def test_a_read_only_location_is_refused_before_the_evaluation():
    """/proc takes no new files even from root (tests run as root here, where chmod 555 does not stop a write)."""
    target = Path("/proc/r.json")
    run = run_cli("evaluate", "--policy", "es", "--episodes", 200, "--out", target)
    one_clear_line(run, target)
    assert "success" not in run.stdout, "it evaluated first"


@posix_users
def test_a_read_only_folder_is_refused_before_the_evaluation(tmp_path):
    if os.geteuid() == 0:
        try:
            run_cli("--help", as_nobody=True)
        except PermissionError:
            pytest.skip("an unprivileged user cannot run this Python (root only sees chmod 555 as writable)")
    folder = Path(tempfile.mkdtemp(prefix="singlib-readonly-"))      # reachable by an unprivileged user
    try:
        os.chmod(folder, 0o555)
        target = folder / "r.json"
        run = run_cli("evaluate", "--policy", "es", "--episodes", 200, "--out", target, as_nobody=True)
        one_clear_line(run, target)
        assert "Permission denied" in run.stderr and "success" not in run.stdout, "it evaluated first"
    finally:
        shutil.rmtree(folder)


@linux_proc
def test_a_read_only_file_system_is_refused(tmp_path):
    with pytest.raises(OutputLocationError, match=r"cannot write the evaluation results to /proc/r\.json"):
        check_writable("/proc/r.json", "evaluation results")


def test_the_library_checks_before_training_too(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x", encoding="utf-8")
    # The dataset does not exist either: the output check comes first, before hours of training.
    with pytest.raises(OutputLocationError, match="autoencoder"):
        train_autoencoder_on_dataset(tmp_path / "no_data", blocker / "ae.pt")
    with pytest.raises(OutputLocationError, match="checkpoints"):
        train_agent(tmp_path / "no_data", tmp_path / "no_ae.pt", "es", blocker / "agent")


def test_any_os_error_is_one_line_naming_the_path(monkeypatch, capsys):
    def fail(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "/data/chunk_00003.npz")

    monkeypatch.setattr(cli, "collect", fail)
    assert cli.main(["collect", "--transitions", "10", "--out", tempfile.mkdtemp()]) == 1
    assert capsys.readouterr().err == "singlib collect: /data/chunk_00003.npz: Permission denied\n"
    assert describe_os_error(OSError(28, "No space left on device", "/a", None, "/b")) == \
        "/a -> /b: No space left on device"


def test_ship_from_a_missing_run_names_what_is_missing(tmp_path):
    run = run_cli("ship", "--run", tmp_path / "nope")
    one_clear_line(run, tmp_path / "nope" / "autoencoder.pt")
    assert "no autoencoder to ship" in run.stderr


def test_the_check_creates_nothing(tmp_path):
    check_writable(tmp_path / "a" / "b" / "r.json", "evaluation results")
    check_writable(tmp_path / "c" / "d", "dataset", folder=True)
    assert list(tmp_path.iterdir()) == [], "a refused or abandoned command leaves no empty folders"
    blocker = tmp_path / "f"
    blocker.write_text("x", encoding="utf-8")
    with pytest.raises(OutputLocationError, match=rf"{blocker} is a file, not a folder"):
        check_writable(blocker / "deeper" / "still" / "r.json", "evaluation results")
