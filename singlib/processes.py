"""Worker processes that never outlive the command that started them.

``worker_pool(workers)`` is the one way singlib starts worker processes (collecting, evaluating, training
many agents): a ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` start method (a fresh
interpreter per worker: no state copied by ``fork``, the same results as one process) whose workers

* **die with their parent.** A parent killed with SIGKILL or SIGTERM cannot clean up, and a plain pool's
  workers then live on, blocked on a queue nobody writes to, holding ~120 MB each. Every worker therefore
  asks the Linux kernel to SIGKILL it when its parent dies (``prctl(PR_SET_PDEATHSIG)``, through ctypes),
  and runs a watchdog thread that ends it as soon as its parent is gone: it waits on the parent's
  *sentinel* (``multiprocessing.parent_process().sentinel``, a handle the operating system marks ready
  when the parent ends, on every platform) -- the portable line where there is no ``prctl`` (macOS,
  Windows: there a parent's death never changes the child's parent pid, so a pid check would wait forever),
  and a second line on Linux;
* **compute on one thread each.** W workers share W cores, so a worker whose environment does not set
  ``OMP_NUM_THREADS`` runs torch (and OpenMP) on one thread: without it each would start one thread per core and
  the workers would slow each other down (2 evaluation workers on 2 cores took 2.7x as long). An initializer
  may set another count (training does, from its ``threads``);
* **ignore Ctrl-C.** The terminal sends SIGINT to the whole process group; the parent alone handles it
  (a worker is started with SIGINT blocked, so even one still importing never prints a KeyboardInterrupt):
  on any exception (Ctrl-C included) leaving the ``with`` block it cancels the queued jobs and stops the
  workers at once instead of waiting for their current job, then re-raises. Work already handed back
  (and saved by the parent) is kept; a job cut off mid-way is simply done again on the next run.

Limits: a worker can only arrange its death once it runs Python code of its own, after the imports of a
spawned interpreter (``singlib`` and the parent's main module: a few seconds); a parent killed before that
leaves workers that end as soon as those imports are done. ``PR_SET_PDEATHSIG`` fires when the *thread* that
started the worker ends, so create the pool in a thread that outlives it (the main thread, as every singlib
command does). ``cap_workers`` keeps a requested number of processes within the cores this process may use
(with a note). A worker killed mid-write leaves
at most a hidden ``.<name>.*.tmp`` file: every singlib write is atomic (``singlib.files``).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import InvalidStateError, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import connection, get_context, parent_process

PR_SET_PDEATHSIG = 1
"""From <linux/prctl.h>: the signal the kernel sends a process when its parent dies."""
WATCHDOG_PERIOD_S = 0.5
"""How often a worker's watchdog thread checks that its parent is still alive (seconds)."""
TERMINATE_GRACE_S = 2.0
"""How long a stopped worker gets to end on SIGTERM before it is sent SIGKILL (seconds)."""


def _ask_kernel_to_kill_me_with_parent() -> bool:
    """Linux only: SIGKILL this process when its parent dies. True if the kernel agreed."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity where the platform says, else all)."""
    if hasattr(os, "process_cpu_count"):             # Python 3.13
        return os.process_cpu_count() or 1
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0)) or 1
    return os.cpu_count() or 1


def cap_workers(workers: int, what: str = "worker processes") -> int:
    """``workers`` (>= 1), but at most the usable cores, with a one-line note on stderr when it caps: more
    processes than cores only share the cores and each costs memory (~120 MB to ~600 MB a worker)."""
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"the number of {what} must be a positive integer, got {workers!r}")
    cores = usable_cores()
    if workers > cores:
        print(f"note: {workers} {what} asked for, this machine has {cores} core(s): using {cores}",
              file=sys.stderr)
        return cores
    return int(workers)


def _watch_parent(parent_pid: int):
    """End this process as soon as its parent is gone: wait on the parent's sentinel (every platform), or,
    without one (not a multiprocessing child), poll for a changed parent id."""
    parent = parent_process()
    if parent is not None and parent.sentinel is not None:
        connection.wait([parent.sentinel])          # returns when the parent process has ended
        os._exit(1)                  # no clean-up to do: the parent that wanted the results is gone
    while True:
        if os.getppid() != parent_pid:
            os._exit(1)
        time.sleep(WATCHDOG_PERIOD_S)


def _one_thread_unless_told():
    """OMP_NUM_THREADS=1 in this worker unless its environment sets it; torch, imported already with the main
    module (spawn), is told too."""
    if "OMP_NUM_THREADS" in os.environ:
        return
    os.environ["OMP_NUM_THREADS"] = "1"
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _init_worker(parent_pid: int, initializer: Callable | None, initargs: tuple):
    """Runs first in every worker: die with the parent, leave Ctrl-C to it, one thread, then the caller's
    initializer."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):                 # blocked since its start (see _Pool): now ignored
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    _ask_kernel_to_kill_me_with_parent()
    # The watchdog also covers a parent that died before the line above took effect (its sentinel is ready).
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="singlib-parent-watchdog", daemon=True).start()
    _one_thread_unless_told()
    if initializer is not None:
        initializer(*initargs)


def _quiet_about_cancelled_jobs(previous_hook):
    """A ``threading.excepthook`` that drops one known, harmless error: when workers die while the pool is
    stopped (e.g. a SIGTERM to the whole process group), the pool's manager thread tries to fail the jobs
    ``_stop_workers`` has already cancelled and raises InvalidStateError (CPython 3.11). Others go on."""
    def hook(args):
        if args.exc_type is InvalidStateError and "ExecutorManagerThread" in type(args.thread).__name__:
            return
        previous_hook(args)
    hook.singlib_quiet = True
    return hook


def _stop_workers(pool: ProcessPoolExecutor):
    """Cancel the queued jobs and end the running workers now (not after their current job): SIGTERM, then
    SIGKILL for any worker still alive after ``TERMINATE_GRACE_S``."""
    if not getattr(threading.excepthook, "singlib_quiet", False):
        threading.excepthook = _quiet_about_cancelled_jobs(threading.excepthook)
    # ProcessPoolExecutor has no public way to stop running jobs before Python 3.14 (terminate_workers):
    # its worker processes are in the private _processes dict, which shutdown() empties: take them first.
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in workers:
        with contextlib.suppress(Exception):
            process.terminate()
    for process in workers:
        with contextlib.suppress(Exception):
            process.join(timeout=TERMINATE_GRACE_S)
    for process in workers:              # SIGTERM can be blocked or ignored (by a job, a library): SIGKILL cannot
        with contextlib.suppress(Exception):
            if process.is_alive():
                process.kill()
                process.join(timeout=5)


class _Pool(ProcessPoolExecutor):
    """A pool that starts its workers with SIGINT blocked: a new process inherits its parent's signal mask,
    so a Ctrl-C while a worker is still importing is held back until ``_init_worker`` ignores it."""

    def _spawn_process(self):
        # _spawn_process is ProcessPoolExecutor's one place that starts a worker (private, Python 3.9-3.14).
        # Only this thread's mask changes, and only while the process starts: the child inherits it; a Ctrl-C
        # meanwhile reaches the parent through its other threads or right after, never lost.
        if not hasattr(signal, "pthread_sigmask"):
            super()._spawn_process()
            return
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            super()._spawn_process()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class WorkerDiedError(OSError):
    """A worker process ended abruptly (SIGKILL, the out-of-memory killer, a crash): one line saying so and what to
    try, instead of the pool's traceback. An OSError, so every command reports it as one line and exits 1."""

    def __init__(self):
        super().__init__("a worker process died in the middle of its work (killed by the system, most often for lack "
                         "of memory); what was saved is kept: run the command again, with fewer --workers if memory "
                         "is short")


@contextlib.contextmanager
def worker_pool(workers: int, initializer: Callable | None = None, initargs: tuple = ()) -> Iterator[
        ProcessPoolExecutor]:
    """``with worker_pool(n) as pool:`` -- a spawn-context process pool whose workers die with this process.

    workers: the number of processes (>= 1), kept as ``pool.workers``. initializer(*initargs) runs in every
    worker after the die-with-parent set-up (e.g. to set torch's thread count). On a normal exit the pool is shut
    down after its jobs; on an exception (Ctrl-C included) the queued jobs are cancelled and the workers
    stopped at once, and the exception goes on; a worker that died (``BrokenProcessPool``: killed by the system,
    often for lack of memory) becomes ``WorkerDiedError``, one line. What the parent had saved is kept.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    pool = _Pool(max_workers=workers, mp_context=get_context("spawn"), initializer=_init_worker,
                 initargs=(os.getpid(), initializer, initargs))
    pool.workers = workers
    try:
        yield pool
    except BrokenProcessPool:
        _stop_workers(pool)
        raise WorkerDiedError() from None
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)
