"""Worker processes die with the command that started them; Ctrl-C ends everything and keeps the work done."""

import contextlib
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from singlib.dataset import load_dataset
from singlib.processes import TERMINATE_GRACE_S, worker_pool

PACKAGE = Path(__file__).resolve().parents[1] / "singlib"
START_TIMEOUT_S = 90          # spawning two workers that import singlib takes seconds on a loaded machine
GONE_WITHIN_S = 5
PARENT_EXIT_S = 30            # a signalled command stops its workers before it exits

posix_signals = pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL, SIGTERM and process groups are POSIX")


def singlib_command(*args) -> subprocess.Popen:
    """Start ``singlib ARGS`` in its own session (so a signal to its group reaches only it and its workers)."""
    return subprocess.Popen([sys.executable, "-m", "singlib.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def workers_of(pid: int, n: int) -> list[psutil.Process]:
    """Wait until process ``pid`` has ``n`` multiprocessing workers; returns them."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            children = psutil.Process(pid).children(recursive=True)
            workers = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
        except psutil.Error:
            workers = []
        if len(workers) >= n:
            return workers
        time.sleep(0.2)
    raise AssertionError(f"process {pid} did not start {n} workers within {START_TIMEOUT_S} s")


def wait_until_working(parent: subprocess.Popen, folder: Path | None):
    """Wait until the workers have handed back work: a chunk on disk (collect) or the bar moving (evaluate).

    A worker can only arrange its death after its interpreter's imports (see singlib.processes); the
    issue is about commands killed during long work, so the test kills them once they are at work.
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    if folder is not None:
        while not list(folder.glob("chunk_*.npz")):
            assert time.monotonic() < deadline, "no chunk was saved"
            time.sleep(0.2)
        return
    seen = threading.Event()

    def read_bar():
        text = ""
        while not seen.is_set() and (block := parent.stderr.read(64)):
            text += block
            if re.search(r"\b[1-9]\d*/\d+ \[", text):
                seen.set()

    threading.Thread(target=read_bar, daemon=True).start()
    assert seen.wait(START_TIMEOUT_S), "the evaluation made no progress"


def alive(process: psutil.Process) -> bool:
    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.Error:
        return False


def seconds_until_gone(processes: list[psutil.Process], limit: float) -> float:
    """Seconds until none of ``processes`` is alive (a zombie counts as gone), or inf past ``limit``."""
    start = time.monotonic()
    while time.monotonic() - start < limit:
        if not any(alive(p) for p in processes):
            return time.monotonic() - start
        time.sleep(0.05)
    return float("inf")


def end_survivors(processes: list[psutil.Process]):
    """Clean-up after a failing test: end the workers it started, by their ids."""
    for p in processes:
        if alive(p):
            p.kill()


def long_command(tmp_path, command: str) -> tuple[Path | None, subprocess.Popen]:
    """A long `singlib collect` (its chunk folder) or `singlib evaluate` (None) on two workers, started."""
    folder = tmp_path / "data" if command == "collect" else None
    if command == "collect":
        args = ("collect", "--transitions", 100_000, "--out", folder, "--workers", 2, "--episodes-per-chunk", 2,
                "--quiet")
    else:
        args = ("evaluate", "--policy", "es", "--episodes", 200, "--workers", 2)
    return folder, singlib_command(*args)


@pytest.mark.parametrize("command, sig", [
    ("collect", signal.SIGKILL), ("collect", signal.SIGTERM), ("evaluate", signal.SIGKILL)])
@posix_signals
def test_killing_a_command_ends_its_workers(tmp_path, command, sig):
    folder, parent = long_command(tmp_path, command)
    workers = []
    try:
        workers = workers_of(parent.pid, 2)
        wait_until_working(parent, folder)
        os.kill(parent.pid, sig)
        # SIGTERM: the parent stops its pool first (terminate, then up to TERMINATE_GRACE_S a worker); on a loaded
        # machine that took over 10 s once. A hang still fails here; the claim under test is the workers' end.
        parent.wait(timeout=PARENT_EXIT_S)
        took = seconds_until_gone(workers, GONE_WITHIN_S)
        print(f"{command}, signal {sig.name}: workers gone {took:.2f} s after the parent died")
        assert took <= GONE_WITHIN_S, f"workers of a {sig.name}-killed `singlib {command}` still alive"
    finally:
        end_survivors(workers)
        if parent.poll() is None:
            parent.kill()


@pytest.mark.parametrize("command", ["collect", "evaluate"])
@posix_signals
def test_a_worker_killed_by_the_system_is_one_line_and_keeps_what_was_saved(tmp_path, command):
    """The out-of-memory killer takes one worker: the command ends with exit 1 and one line saying what died and
    what to try, not the pool's traceback; collect keeps its chunks."""
    folder, parent = long_command(tmp_path, command)
    workers = []
    try:
        workers = workers_of(parent.pid, 2)
        wait_until_working(parent, folder)
        workers[0].kill()                                   # as the OOM killer does: SIGKILL to one worker
        _, err = parent.communicate(timeout=60)
        said = [line for line in err.replace("\r", "\n").splitlines() if "a worker process died" in line]
        assert parent.returncode == 1, err[-2000:]
        assert len(said) == 1 and "lack of memory" in said[0] and "Traceback" not in err, err[-2000:]
        if folder is not None:
            assert list(folder.glob("chunk_*.npz")), "the chunks saved before stay"
    finally:
        end_survivors(workers)
        if parent.poll() is None:
            parent.kill()


@posix_signals
def test_ctrl_c_ends_collect_cleanly_and_keeps_its_chunks(tmp_path):
    folder = tmp_path / "data"
    parent = singlib_command("collect", "--transitions", 100_000, "--out", folder, "--workers", 2,
                             "--episodes-per-chunk", 2, "--quiet")
    workers = []
    try:
        workers = workers_of(parent.pid, 2)
        wait_until_working(parent, folder)
        os.killpg(parent.pid, signal.SIGINT)                  # what Ctrl-C in a terminal does: the whole group
        start = time.monotonic()
        _, stderr = parent.communicate(timeout=30)
        ended = time.monotonic() - start
        print(f"Ctrl-C: collect ended {ended:.2f} s later")
        assert parent.returncode == 130 and "interrupted" in stderr and "Traceback" not in stderr, stderr[-2000:]
        assert seconds_until_gone(workers, GONE_WITHIN_S) <= GONE_WITHIN_S
    finally:
        end_survivors(workers)
        if parent.poll() is None:
            parent.kill()
    kept = sorted(folder.glob("chunk_*.npz"))
    assert kept and not list(folder.glob(".*.tmp")), "complete chunks kept, no half-written file"
    done = subprocess.run([sys.executable, "-m", "singlib.cli", "collect", "--transitions", "10", "--out", str(folder),
                           "--workers", "1", "--episodes-per-chunk", "2", "--quiet"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr                   # the same command resumes
    assert len(load_dataset(folder)) == 10


@posix_signals
def test_ctrl_c_while_the_workers_start_is_one_line(tmp_path):
    """Workers still importing (they cannot ignore SIGINT yet themselves) print no KeyboardInterrupt."""
    parent = singlib_command("collect", "--transitions", 100_000, "--out", tmp_path / "data", "--workers", 2,
                             "--quiet")
    workers = []
    try:
        workers = workers_of(parent.pid, 2)
        for _ in range(6):                                    # Ctrl-C reaching them while they import (seconds)
            time.sleep(0.3)
            for worker in workers:
                with contextlib.suppress(psutil.Error):
                    worker.send_signal(signal.SIGINT)
        os.killpg(parent.pid, signal.SIGINT)
        _, stderr = parent.communicate(timeout=60)
        assert parent.returncode == 130 and "Traceback" not in stderr, stderr[-3000:]
        assert stderr.strip().splitlines() == [stderr.strip()] and "interrupted" in stderr
        assert seconds_until_gone(workers, GONE_WITHIN_S) <= GONE_WITHIN_S
    finally:
        end_survivors(workers)
        if parent.poll() is None:
            parent.kill()


def _stop_a_running_job(pool_args=()) -> tuple[float, list]:
    """Start a pool, run a 120-s job, raise inside the block: (seconds from the raise to the pool's exit, workers)."""
    with pytest.raises(RuntimeError, match="stop"), worker_pool(1, *pool_args) as pool:
        assert pool.submit(os.getpid).result(timeout=START_TIMEOUT_S) > 0     # the worker is up, initializer run
        job = pool.submit(time.sleep, 120)
        while not job.running():
            time.sleep(0.05)
        # psutil, not multiprocessing's is_alive: the pool's own manager thread also reaps its workers, and a
        # Process whose child another thread reaped can read as alive for a moment (waitpid says ECHILD).
        workers = [psutil.Process(process.pid) for process in pool._processes.values()]
        raised_at = time.monotonic()          # timed from the exception, not from the (slow when busy) worker start
        raise RuntimeError("stop")
    return time.monotonic() - raised_at, workers


def test_an_exception_in_the_pool_stops_running_jobs_at_once():
    seconds, workers = _stop_a_running_job()
    assert seconds < TERMINATE_GRACE_S + 10
    assert workers and seconds_until_gone(workers, GONE_WITHIN_S) <= GONE_WITHIN_S


@posix_signals
def test_a_worker_that_ignores_sigterm_is_killed():
    """A job (or a library it calls) may block or ignore SIGTERM: the pool then sends SIGKILL."""
    seconds, workers = _stop_a_running_job((signal.signal, (signal.SIGTERM, signal.SIG_IGN)))
    assert TERMINATE_GRACE_S - 0.5 < seconds < TERMINATE_GRACE_S + 10, "SIGTERM ignored, then SIGKILL"
    assert workers and seconds_until_gone(workers, GONE_WITHIN_S) <= GONE_WITHIN_S


def _threads_in_a_worker(_):
    import torch

    return os.environ.get("OMP_NUM_THREADS"), torch.get_num_threads()


def test_a_worker_computes_on_one_thread_unless_its_environment_says_otherwise(monkeypatch):
    """W workers on W cores: without OMP_NUM_THREADS each worker's torch would start a thread per core."""
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with worker_pool(1) as pool:
        assert pool.submit(_threads_in_a_worker, None).result(timeout=120) == ("1", 1)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")                 # the user's own choice is kept
    with worker_pool(1) as pool:
        assert pool.submit(_threads_in_a_worker, None).result(timeout=120) == ("2", 2)


def test_every_worker_pool_is_the_one_that_dies_with_its_parent():
    """Everyone starts workers through singlib.processes.worker_pool, never a plain ProcessPoolExecutor."""
    sources = [*PACKAGE.glob("*.py"), *PACKAGE.parent.glob("benchmarks/*.py"), *PACKAGE.parent.glob("experiments/*.py")]
    plain_pools = [p.name for p in sources if p.name != "processes.py"
                   and any(word in p.read_text(encoding="utf-8")
                           for word in ("ProcessPoolExecutor", "multiprocessing"))]
    assert plain_pools == []
    assert all("worker_pool(" in (PACKAGE / name).read_text(encoding="utf-8")
               for name in ("dataset.py", "evaluation.py", "training.py"))
