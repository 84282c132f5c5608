"""One writer per output: every command that writes a folder or file refuses a second writer in one line;
a file and its digest are renamed as a pair; the lock's fallback (no fcntl, as on Windows) works too.

The command-pair tests start the first command in a process whose command function waits (after everything
``singlib.cli.main`` does before it) until the test lets it go, so the second command always meets a first one
that is running -- deterministic, whatever the machine's load -- and the first one then finishes its work.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import singlib_cli

from singlib import files
from singlib.cli import main
from singlib.files import OutputLockedError, output_lock, verify_digest

START_TIMEOUT_S = 120
needs_fcntl = pytest.mark.skipif(files.fcntl is None, reason="flock needs fcntl (POSIX); Windows uses the fallback")
posix_signals = pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL/SIGTERM semantics of POSIX")

# The first command of a pair: its command function (e.g. singlib.cli._train) waits for the file GO before it
# starts, after writing HELD; everything main() does before the command function (checks, locks) has run.
PAUSED_COMMAND = textwrap.dedent("""
    import sys, time, pathlib
    import singlib.cli as cli
    held, go = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
    def paused(function):
        def run(args):
            held.write_text("held", encoding="utf-8")
            while not go.exists():
                time.sleep(0.05)
            return function(args)
        return run
    for name in ("_collect", "_train_ae", "_train", "_train_all", "_reproduce", "_evaluate", "_demo"):
        setattr(cli, name, paused(getattr(cli, name)))
    sys.exit(cli.main(sys.argv[3:]))
""")


@contextlib.contextmanager
def paused_command(tmp_path: Path, *args):
    """Start ``singlib ARGS`` paused at its command function; yields (process, go): touch ``go`` to let it run."""
    held, go = tmp_path / f"held_{time.monotonic_ns()}", tmp_path / f"go_{time.monotonic_ns()}"
    process = subprocess.Popen([sys.executable, "-c", PAUSED_COMMAND, str(held), str(go), *map(str, args)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8")
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not held.exists():
            if process.poll() is not None:
                raise AssertionError(f"the first command ended early: {process.communicate()[1][-2000:]}")
            assert time.monotonic() < deadline, "the first command did not start"
            time.sleep(0.05)
        yield process, go
    finally:
        go.touch()
        if process.poll() is None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=START_TIMEOUT_S)
        if process.poll() is None:
            process.kill()
            process.wait()


def snapshot(folder: Path) -> dict:
    """Every file under ``folder`` with its size and modification time (to see that nothing was written)."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()} if folder.exists() else {}


def pairs(tiny):
    data, ae, _ = tiny
    agent = ["--dataset", data, "--autoencoder", ae, "--epochs", 1, "--hidden", 16, 16, "--batch-size", 32, "--quiet"]
    return {
        # the issue's probe: LES and sparse into one folder (which then mixed the two runs' files)
        "train/train": (["train", "--reward", "les", *agent, "--validation-scenes", 0],
                        ["train", "--reward", "sparse", *agent, "--validation-scenes", 1], "M", True),
        "collect/collect": (["collect", "--transitions", 20, "--workers", 1, "--episodes-per-chunk", 2, "--quiet"],
                            ["collect", "--transitions", 20, "--workers", 1, "--episodes-per-chunk", 2, "--quiet"],
                            "D", True),
        "train-ae/train-ae": (["train-ae", "--dataset", data, "--images", 40, "--epochs", 1, "--latent-dim", 8,
                               "--quiet"],
                              ["train-ae", "--dataset", data, "--images", 40, "--epochs", 1, "--latent-dim", 16,
                               "--quiet"], "ae.pt", False),
        "train-all/train-all": (["train-all", "--rewards", "es", "--seeds", 0, "--workers", 1, *agent,
                                 "--validation-scenes", 0],
                                ["train-all", "--rewards", "es", "--seeds", 0, "--workers", 1, *agent,
                                 "--validation-scenes", 0], "A", True),
        "evaluate/evaluate": (["evaluate", "--policy", "es", "--episodes", 1, "--workers", 1, "--quiet"],
                              ["evaluate", "--policy", "les", "--episodes", 1, "--workers", 1, "--quiet"],
                              "es.json", False),
        "reproduce/reproduce": (["reproduce", "--quick", "--quick-episodes", 1, "--workers", 1],
                                ["reproduce", "--quick", "--quick-episodes", 1, "--workers", 1], "R", None),
    }


PAIRS = ["train/train", "collect/collect", "train-ae/train-ae", "train-all/train-all", "evaluate/evaluate",
         "reproduce/reproduce"]


@posix_signals
@pytest.mark.parametrize("pair", PAIRS)
def test_a_second_writer_is_refused_in_one_line(tiny_run, tmp_path, capsys, pair):
    first, second, out_name, finish = pairs(tiny_run)[pair]
    out = tmp_path / out_name
    with paused_command(tmp_path, *first, "--out", out) as (process, go):
        before = snapshot(out if out.is_dir() else tmp_path)
        capsys.readouterr()
        status = main([*map(str, second), "--out", str(out)])     # in this process: no second start-up to wait for
        stderr = capsys.readouterr().err
        lines = stderr.strip().splitlines()
        assert status == 1, stderr[-2000:]
        assert len(lines) == 1 and f"pid {process.pid}" in lines[0] and "another singlib process" in lines[0], lines
        assert snapshot(out if out.is_dir() else tmp_path) == before, "the refused command wrote nothing"
        if finish is None:                      # reproduce: a few minutes of work; end it the polite way
            process.send_signal(signal.SIGTERM)
        go.touch()
        _, stderr = process.communicate(timeout=600)
    if finish is None:
        assert process.returncode == 143 and "interrupted" in stderr, stderr[-2000:]
        return
    assert process.returncode == 0, stderr[-2000:]
    if pair == "train/train":                   # the first run's files, all of them
        report = json.loads((out / "report.json").read_text(encoding="utf-8"))
        assert report["reward"] == "les" and report["validation_scenes"] == 0
    # the lock went with the command that held it: the second command now runs
    assert not list(tmp_path.rglob("*.singlib.lock")) and not list(tmp_path.rglob(".singlib.lock"))


@posix_signals
def test_train_into_an_agent_folder_of_a_running_train_all_is_refused(tiny_run, tmp_path):
    data, ae, _ = tiny_run
    agent = ["--dataset", data, "--autoencoder", ae, "--epochs", 1, "--hidden", 16, 16, "--validation-scenes", 0,
             "--quiet"]
    with paused_command(tmp_path, "train-all", "--rewards", "es", "--seeds", 3, "--workers", 1, *agent,
                        "--out", tmp_path / "A") as (process, _go):
        refused = singlib_cli("train", "--reward", "es", "--seed", 3, *agent, "--out", tmp_path / "A" / "rl-es_seed3")
        assert refused.returncode == 1 and f"pid {process.pid}" in refused.stderr, refused.stderr[-2000:]
        assert "rl-es_seed3" in refused.stderr
        process.send_signal(signal.SIGTERM)


# --- the lock itself -----------------------------------------------------------------------------------------

HOLD_LOCK = textwrap.dedent("""
    import sys, time
    from singlib import files
    files.LOCK_METHOD = sys.argv[3]
    with files.output_lock(sys.argv[1], "test output", folder=True):
        open(sys.argv[2], "w", encoding="utf-8").close()
        time.sleep(600)
""")


def hold_lock(folder: Path, method: str, tmp_path: Path) -> subprocess.Popen:
    """A process that holds ``folder``'s lock (with ``method``) until killed."""
    ready = tmp_path / f"ready_{method}_{time.monotonic_ns()}"        # one a holder: never an earlier one's
    process = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(folder), str(ready), method])
    deadline = time.monotonic() + START_TIMEOUT_S
    while not ready.exists():
        assert process.poll() is None and time.monotonic() < deadline, "the lock holder did not start"
        time.sleep(0.05)
    return process


METHODS = [pytest.param("flock", marks=needs_fcntl), "exclusive-file"]


def own_record() -> list[str]:
    """What a lock file of this process holds, split: its pid and its start-time token."""
    return [str(os.getpid()), files.process_start_time(os.getpid()) or "-"]


@posix_signals
@pytest.mark.parametrize("method", METHODS)
def test_a_lock_is_refused_while_held_and_free_after_its_holder_is_killed(tmp_path, monkeypatch, method):
    monkeypatch.setattr(files, "LOCK_METHOD", method)
    folder = tmp_path / "out"
    holder = hold_lock(folder, method, tmp_path)
    try:
        with pytest.raises(OutputLockedError, match=rf"pid {holder.pid}\).*test output.*\.singlib\.lock"), \
                output_lock(folder, "test output", folder=True):
            pass
    finally:
        holder.kill()                               # no clean-up: flock dies with it, the lock file stays stale
        holder.wait()
    with output_lock(folder, "test output", folder=True):
        assert (folder / ".singlib.lock").read_text(encoding="utf-8").split() == own_record()
    assert not (folder / ".singlib.lock").exists(), "the lock file is removed on release"


@pytest.mark.parametrize("method", METHODS)
def test_lock_in_one_process_and_clean_up(tmp_path, monkeypatch, method):
    monkeypatch.setattr(files, "LOCK_METHOD", method)
    target = tmp_path / "new" / "deeper" / "model.pt"
    with output_lock(target, "model", folder=False), pytest.raises(OutputLockedError, match=rf"pid {os.getpid()}"), \
            output_lock(target, "model", folder=False):
        pass
    assert not (tmp_path / "new").exists(), "folders made for a lock are removed again when left empty"
    # a stale fallback lock file (its pid is gone) is taken over
    folder = tmp_path / "stale"
    folder.mkdir()
    (folder / ".singlib.lock").write_text("999999999\n", encoding="utf-8")
    with output_lock(folder, "folder", folder=True):
        assert (folder / ".singlib.lock").read_text(encoding="utf-8").split() == own_record()


def test_stale_temp_files_of_dead_writers_are_removed_and_live_ones_kept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    sub = tmp_path / "agents" / "rl_seed0"
    sub.mkdir(parents=True)
    stale = [tmp_path / f".manifest.json.{dead_pid}-abc123.tmp", sub / f".last.pt.{dead_pid}-x_y9.tmp"]
    live = tmp_path / f".chunk_00001.npz.{os.getppid()}-q1w2e3.tmp"        # our parent runs: not stale
    foreign = tmp_path / ".notes.txt.tmp"                                   # not one of our names
    for path in (*stale, live, foreign):
        path.write_bytes(b"x" * 100)
    with output_lock(tmp_path, "run", folder=True):
        pass
    assert not any(p.exists() for p in stale) and live.exists() and foreign.exists()
    # beside a file output: only that file's temp files
    beside = [tmp_path / f".ae.pt.{dead_pid}-aaaa.tmp", tmp_path / f".ae.pt.sha256.{dead_pid}-bbbb.tmp"]
    other = tmp_path / f".es.json.{dead_pid}-cccc.tmp"
    for path in (*beside, other):
        path.write_bytes(b"x")
    with output_lock(tmp_path / "ae.pt", "autoencoder", folder=False):
        pass
    assert not any(p.exists() for p in beside) and other.exists()


def test_temp_files_carry_their_writers_pid(tmp_path, monkeypatch):
    seen = []
    original = files._temp_beside

    def spy(path):
        fd, name = original(path)
        seen.append(Path(name).name)
        return fd, name

    monkeypatch.setattr(files, "_temp_beside", spy)
    files.atomic_write_json(tmp_path / "m.json", {"a": 1}, digest=True)
    assert len(seen) == 2 and all(files._TEMP_NAME.match(n)["pid"] == str(os.getpid()) for n in seen)


# --- a file and its digest, written by two processes at once ----------------------------------------------------

WRITER = textwrap.dedent("""
    import sys
    from singlib import files
    files.LOCK_METHOD = sys.argv[3]
    for i in range(int(sys.argv[2])):
        files.atomic_write_json(sys.argv[1], {"writer": sys.argv[4], "i": i, "pad": "x" * (i % 50)}, digest=True)
""")


@pytest.mark.parametrize("method", METHODS)
def test_two_processes_writing_one_file_never_leave_it_beside_the_others_digest(tmp_path, monkeypatch, method):
    """Two writers, 400 writes each, while this process checks the pair: every check and the end agree (without
    the pair's lock, a check between a writer's two renames, or after two writers' renames interleaved, fails)."""
    monkeypatch.setattr(files, "LOCK_METHOD", method, raising=False)   # every process of a machine locks alike
    path = tmp_path / "manifest.json"
    files.atomic_write_json(path, {"writer": "none"}, digest=True)
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, str(path), "400", method, name])
               for name in ("a", "b")]
    failures = checks = 0
    try:
        while any(w.poll() is None for w in writers):
            try:
                verify_digest(path, "test file")
            except ValueError:
                failures += 1
            checks += 1
    finally:
        for w in writers:
            w.wait(timeout=300)
    assert all(w.returncode == 0 for w in writers)
    verify_digest(path, "test file")
    print(f"{method}: {checks} checks during the writes, {failures} failed")
    assert failures == 0 and checks > 0
    assert not list(tmp_path.glob(".*.tmp")) and not list(tmp_path.glob(".*.lock"))


# --- nested outputs: a folder inside, or around, one another command writes ---------------------------------------

@posix_signals
def test_collect_into_the_folder_of_a_running_reproduce_is_refused(tmp_path, capsys):
    run = tmp_path / "R"
    with paused_command(tmp_path, "reproduce", "--quick", "--quick-episodes", 1, "--workers", 1, "--out", run) as (
            process, _go):
        before = snapshot(run)
        capsys.readouterr()
        status = main(["collect", "--transitions", "10", "--workers", "1", "--quiet", "--out", str(run / "dataset")])
        lines = capsys.readouterr().err.strip().splitlines()
        assert status == 1 and len(lines) == 1, lines
        assert f"pid {process.pid}" in lines[0] and f"the folder {run}" in lines[0], lines
        assert snapshot(run) == before, "the refused command wrote nothing"
        process.send_signal(signal.SIGTERM)


@posix_signals
@pytest.mark.parametrize("method", METHODS)
def test_folders_around_and_inside_a_held_one_are_refused(tmp_path, monkeypatch, method):
    monkeypatch.setattr(files, "LOCK_METHOD", method)
    run = tmp_path / "run"
    holder = hold_lock(run, method, tmp_path)
    try:
        for inner, folder in ((run / "dataset", True), (run / "agents" / "rl_seed0", True), (run / "es.json", False)):
            with pytest.raises(OutputLockedError, match=rf"pid {holder.pid}.*the folder {run} around it"), \
                    output_lock(inner, "test output", folder=folder):
                pass
        assert not (run / "dataset").exists() and not (run / "agents").exists(), "nothing made for a refused lock"
        with output_lock(tmp_path / "elsewhere", "test output", folder=True):      # a sibling is free
            pass
    finally:
        holder.kill()
        holder.wait()
    inner = run / "dataset"
    holder = hold_lock(inner, method, tmp_path)
    try:
        with pytest.raises(OutputLockedError, match=rf"pid {holder.pid}.*inside this folder"), \
                output_lock(tmp_path, "test output", folder=True):
            pass
    finally:
        holder.kill()
        holder.wait()
    with output_lock(run, "test output", folder=True), output_lock(inner, "test output", folder=True):
        pass                                          # this process's own nested locks are allowed (train-all)


# --- the lock-file fallback (no fcntl) ---------------------------------------------------------------------------

def test_a_process_start_time_tells_a_reused_pid_from_its_first_owner(monkeypatch):
    mine = files.process_start_time(os.getpid())
    assert mine == files.process_start_time(os.getpid())
    if sys.platform.startswith("linux") or sys.platform == "win32":
        assert mine is not None
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
        try:
            time.sleep(0.05)
            assert files.process_start_time(child.pid) not in (None, mine)
        finally:
            child.kill()
            child.wait()
    monkeypatch.setattr(sys, "platform", "darwin")     # elsewhere: unknown, and a lock relies on the pid alone
    assert files.process_start_time(os.getpid()) is None


def _aged(path: Path, seconds: float) -> Path:
    old = time.time() - seconds
    os.utime(path, (old, old))
    return path


def test_the_fallback_takes_over_empty_unreadable_and_reused_pid_lock_files(tmp_path, monkeypatch):
    monkeypatch.setattr(files, "LOCK_METHOD", "exclusive-file")
    folder = tmp_path / "out"
    folder.mkdir()
    lock = folder / ".singlib.lock"
    parent = os.getppid()                              # a process that runs, but is not the lock's owner
    for content in (b"", b"\x00\xff garbage", f"{parent} not-its-start-time\n".encode()):
        lock.write_bytes(content)
        _aged(lock, 60)
        with output_lock(folder, "folder", folder=True):
            assert lock.read_text(encoding="utf-8").split() == own_record()
        assert not lock.exists()
    # a complete record of a running process is a holder: refused, naming the file to delete if it is not one
    start = files.process_start_time(parent) or "-"
    lock.write_text(f"{parent} {start}\n", encoding="utf-8")
    with pytest.raises(OutputLockedError, match=rf"pid {parent}\).*delete {lock}"), \
            output_lock(folder, "folder", folder=True):
        pass
    # an empty file that has just appeared may be a holder writing it (no hard links): not taken at once
    lock.write_bytes(b"")
    with pytest.raises(OutputLockedError), output_lock(folder, "folder", folder=True):
        pass


def test_a_take_over_never_deletes_the_lock_another_process_has_just_taken(tmp_path):
    """The race of two take-overs, step by step: both judged the stale file free; the first deleted it and created
    its own; the second's take-over must leave that one in place."""
    lock = tmp_path / ".singlib.lock"
    stale = b"999999999 -\n"
    lock.write_bytes(stale)
    files._take_over(lock, stale)                          # the first process
    assert not lock.exists()
    lock.write_bytes(f"{os.getppid()} -\n".encode())     # ... and its new lock
    files._take_over(lock, stale)                          # the second process, acting on what it read before
    assert lock.read_bytes() == f"{os.getppid()} -\n".encode()
    assert not list(tmp_path.glob("*.takeover"))
    # a guard left by a process killed during a take-over is removed once old
    guard = tmp_path / ".singlib.lock.takeover"
    guard.write_bytes(b"")
    lock.write_bytes(stale)
    files._take_over(lock, stale)
    assert lock.exists(), "a fresh guard: another process is taking it over"
    _aged(guard, 60)
    files._take_over(lock, stale)                          # removes the old guard ...
    files._take_over(lock, stale)                          # ... and takes over
    assert not lock.exists()


CONTENDER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from singlib import files
    files.LOCK_METHOD = "exclusive-file"
    folder, go, winners, ready = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[5])
    ready.touch()
    while not go.exists():
        pass
    try:
        with files.output_lock(folder, "test output", folder=True):
            with open(winners, "a", encoding="utf-8") as log:
                log.write(f"{sys.argv[4]}\\n")
            time.sleep(1.5)
    except files.OutputLockedError:
        pass
""")


@posix_signals
def test_of_several_processes_taking_over_one_stale_lock_file_one_wins(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    for round_ in range(4):
        (folder / ".singlib.lock").write_text("999999999 -\n", encoding="utf-8")
        go, winners = tmp_path / f"go{round_}", tmp_path / f"winners{round_}"
        ready = [tmp_path / f"ready{round_}_{i}" for i in range(3)]
        contenders = [subprocess.Popen([sys.executable, "-c", CONTENDER, str(folder), str(go), str(winners), str(i),
                                        str(ready[i])]) for i in range(3)]
        deadline = time.monotonic() + START_TIMEOUT_S
        while not all(path.exists() for path in ready):     # all started and spinning on GO
            assert time.monotonic() < deadline, "the contenders did not start"
            assert all(contender.poll() is None for contender in contenders), "a contender ended before GO"
            time.sleep(0.05)
        go.touch()
        for contender in contenders:
            assert contender.wait(timeout=START_TIMEOUT_S) == 0
        assert len(winners.read_text(encoding="utf-8").split()) == 1, f"round {round_}: two holders at once"
