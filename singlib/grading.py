"""The instructor's grade of a learner's policy (``singlib grade-policy FILE.py``): observations out, actions in.

``singlib.evaluation.check_policy`` checks a policy's interface and catches honest mistakes, in the learner's own
process, where a policy can reach the env and its simulator (``sys._getframe``, ``gc``), rebuild the scene from
the seed ``reset`` hands it, or behave only on the scenes it knows. ``grade_policy`` takes those away:

* **a separate process** (``singlib/grading_child.py``, started as a script that imports nothing of singlib)
  loads the policy class from FILE and holds nothing of the world: this process runs the simulation and sends the
  policy only what the robot observes (``singlib.evaluation.OBSERVED_INFO_KEYS``: V, the height map, the target's
  mask, the edge distances, its own last push) and reads back only two numbers a push, as JSON (never a pickle:
  nothing the learner's process sends can run here);
* **scenes nobody has seen**: ``grading_seeds(n, seed_offset)`` lie in [2^32, 2^32 + 2^31), a range no other scene
  set of singlib draws from (evaluation [0, 2^31), validation [2^31, 2^32), the dataset's and the experts' in
  [0, 2^31)); the instructor picks ``seed_offset`` and keeps it to themselves;
* **no seed**: ``reset(seed)`` receives the episode's number (0, 1, ...) in place of the scene's seed, so a random
  policy stays reproducible and the scene cannot be rebuilt from it;
* **a time limit** on every call (``reset``, ``act``; the file's import and the policy's construction have their own);
* **its own records**: success, pushes and endings are computed from the episodes this process played
  (``singlib.evaluation.summarize``); no result the learner made is read.

It is not a sandbox: the policy's process runs with the grader's user and permissions, so code written to break
out (reading the parent's command line or memory through /proc, the file system, the network) is not stopped.
Run untrusted files as another user or in a container.
"""

from __future__ import annotations

import json
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import suppress
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .config import SingulationConfig, __version__
from .env import SingulationEnv
from .evaluation import OBSERVED_INFO_KEYS, summarize
from .files import atomic_write_text, json_text, plain, sha256_file
from .grading_child import HEADER_FORMAT, HEADER_SIZE
from .rollout import run_episode
from .terminal import Ending

GRADING_SCENE_BASE = 2 ** 32
"""The grading scenes' seeds lie in [GRADING_SCENE_BASE, GRADING_SCENE_BASE + 2^31): above the evaluation
([0, 2^31)) and validation ([2^31, 2^32)) scenes, and the dataset's and the experts' (both in [0, 2^31))."""
CHILD_SCRIPT = Path(__file__).with_name("grading_child.py")
"""The policy's process runs this file as a script (so that it imports nothing of singlib)."""
ACTION_TIME_LIMIT_S = 10.0
"""The default limit of one ``reset`` or ``act`` call, s: far above what the heuristics and the shipped actors take
a push (docs/performance.md, "Validation" and "ES and LES")."""
LOAD_TIME_LIMIT_S = 120.0
"""The default limit of importing the file and making the policy, s: generous, since importing torch and loading a
model can take seconds on a busy machine."""
MAX_REPLY_BYTES = 65536
"""The longest reply the policy's process may send (an action is ~40 bytes; an error line ~500)."""


class PolicyFileError(Exception):
    """FILE gives no gradable policy (missing, a syntax error, no policy class, a bad action, an exception, a
    hang); ``str()`` is one line: the file, then the problem."""

    def __init__(self, file, problem: str):
        super().__init__(f"{file}: {problem}")
        self.file, self.problem = str(file), problem


def grading_seeds(n: int, seed_offset: int) -> list[int]:
    """n scene seeds of the grading set of ``seed_offset`` (a non-negative int), all in
    [GRADING_SCENE_BASE, GRADING_SCENE_BASE + 2^31): never an evaluation, validation, dataset or expert scene.
    The same offset gives the same seeds; ``rollout.scene_seeds``'s draws use another stream (key 2)."""
    if n < 0:
        raise ValueError(f"the number of scenes must be >= 0, got {n}")
    if isinstance(seed_offset, bool) or int(seed_offset) != seed_offset or seed_offset < 0:
        raise ValueError(f"the seed offset must be a non-negative integer, got {seed_offset!r}")
    rng = np.random.default_rng([int(seed_offset), 2])
    return [GRADING_SCENE_BASE + int(s) for s in rng.integers(0, 2 ** 31, n)]


def observed(info: dict) -> dict:
    """What the policy's process receives of the env's info: the OBSERVED_INFO_KEYS entries, copied (arrays as
    NumPy arrays: ``visual_state`` (128, 128) float32, ``heightmap`` (128, 128) float32 m, ``target_mask``
    (128, 128) bool, ``edge_distances`` (4,) float32)."""
    return {key: (np.array(value) if isinstance(value, np.ndarray) else plain(value))
            for key, value in info.items() if key in OBSERVED_INFO_KEYS}


class PolicyProcess:
    """The learner's policy in its own process (``singlib/grading_child.py``): ``start`` loads it (within
    ``load_limit`` s), ``reset`` and ``act`` are calls with a time limit each, ``close`` ends it (and anything it
    started). A context manager; every problem is a PolicyFileError naming ``file``."""

    def __init__(self, file, policy_class: str | None = None):
        self.file, self.policy_class = str(file), policy_class
        self.process, self.identity = None, None
        self.slowest = 0.0                      # s, the longest reset() or act() call so far
        self._replies: queue.Queue = queue.Queue()
        self._stderr = None

    def __enter__(self):
        return self

    def __exit__(self, *_):
        self.close()

    def start(self, load_limit: float = LOAD_TIME_LIMIT_S) -> dict:
        """Start the process and load the policy; returns {"name", "class"} of the policy it made."""
        self._stderr = tempfile.TemporaryFile()      # noqa: SIM115 (closed by close(), with the process)
        command = [sys.executable, str(CHILD_SCRIPT), str(Path(self.file).resolve())]
        if self.policy_class:
            command.append(self.policy_class)
        self.process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
                                        start_new_session=os.name == "posix")
        threading.Thread(target=self._read_replies, daemon=True).start()
        reply = self._reply(load_limit, "loading the policy (importing the file and making the policy)",
                            "--load-time-limit")
        if "error" in reply:
            raise PolicyFileError(self.file, reply["error"])
        ready = reply.get("ready")
        if set(reply) != {"ready"} or not isinstance(ready, dict) or set(ready) != {"name", "class"} \
                or not all(isinstance(v, str) for v in ready.values()):
            raise PolicyFileError(self.file, "its process sent something other than the grader's messages")
        self.identity = {k: "".join(c if c.isprintable() else "?" for c in v)[:80] for k, v in ready.items()}
        return self.identity

    def reset(self, seed: int, limit: float, where: str) -> None:
        """The policy's ``reset(seed)``; ``where`` (e.g. "in episode 3") goes into an error's line."""
        reply = self._call({"op": "reset", "seed": int(seed)}, limit, f"reset() {where}")
        if reply != {"ok": True}:
            raise PolicyFileError(self.file, f"its process sent something other than the grader's messages {where}")

    def act(self, info: dict, limit: float, where: str) -> np.ndarray:
        """The policy's action on the observed ``info``: float32 (2,) in [-1, 1]."""
        reply = self._call({"op": "act", "info": observed(info)}, limit, f"act() {where}")
        action = reply.get("action") if set(reply) == {"action"} else None
        if not (isinstance(action, list) and len(action) == 2
                and all(isinstance(a, (int, float)) and not isinstance(a, bool) and -1 <= a <= 1 for a in action)):
            raise PolicyFileError(self.file, f"its process sent something other than an action {where}")
        return np.array(action, np.float32)

    def close(self) -> None:
        """End the process, and on POSIX every process it started (its process group), at once: the policy holds
        nothing worth a clean exit, and a process that hangs or stops reading must not block this one."""
        if self.process is None:
            return
        if os.name == "posix" and self.process.returncode is None:     # not yet reaped: its group id is its own
            with suppress(OSError):
                os.killpg(self.process.pid, signal.SIGKILL)
        with suppress(OSError):
            self.process.kill()
        self.process.wait()
        for stream in (self.process.stdin, self.process.stdout, self._stderr):
            with suppress(OSError, ValueError):
                stream.close()
        self.process = None

    # --- the protocol (singlib/grading_child.py's docstring) ---

    def _send(self, message: dict) -> None:
        payload = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        self.process.stdin.write(struct.pack(HEADER_FORMAT, len(payload)) + payload)
        self.process.stdin.flush()

    def _call(self, message: dict, limit: float, what: str) -> dict:
        # The write runs in its own thread: a process that stops reading cannot block this one past the limit.
        def send():
            with suppress(OSError, ValueError):
                self._send(message)

        start = time.perf_counter()
        threading.Thread(target=send, daemon=True).start()
        reply = self._reply(limit, what, "--action-time-limit")
        self.slowest = max(self.slowest, time.perf_counter() - start)
        if "error" in reply:
            raise PolicyFileError(self.file, f"{reply['error']} ({what.split(' ', 1)[1]})")
        return reply

    def _read_replies(self) -> None:
        stream = self.process.stdout
        while True:
            try:
                header = stream.read(HEADER_SIZE)
                if len(header) < HEADER_SIZE:
                    break
                size = struct.unpack(HEADER_FORMAT, header)[0]
                if size > MAX_REPLY_BYTES:
                    self._replies.put(b"\0too long")
                    break
                payload = stream.read(size)
                if len(payload) < size:
                    break
            except (OSError, ValueError):
                break
            self._replies.put(payload)
        self._replies.put(None)

    def _reply(self, limit: float, what: str, option: str) -> dict:
        try:
            payload = self._replies.get(timeout=limit)
        except queue.Empty:
            raise PolicyFileError(self.file, f"{what} gave no answer within {limit:g} s (a hang? {option} sets "
                                             "the limit)") from None
        if payload is None:
            raise PolicyFileError(self.file, f"its process ended during {what}{self._death()}")
        try:
            reply = json.loads(payload.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            reply = None
        if not isinstance(reply, dict) or ("error" in reply and not (set(reply) == {"error"}
                                                                     and isinstance(reply["error"], str))):
            raise PolicyFileError(self.file, f"its process sent something other than the grader's messages "
                                             f"during {what}")
        if "error" in reply:
            reply["error"] = "".join(c if c.isprintable() else " " for c in reply["error"])[:500]
        return reply

    def _death(self) -> str:
        """' (exit status N: its last line of output)' of a process that ended."""
        try:
            status = self.process.wait(timeout=2)
        except subprocess.TimeoutExpired:
            return ""
        last = ""
        with suppress(OSError, ValueError):
            self._stderr.seek(0)
            lines = [line.strip() for line in self._stderr.read().decode("utf-8", "replace").splitlines()]
            last = next((line for line in reversed(lines) if line), "")
        return f" (exit status {status}" + (f"; its last output: {last[:200]}" if last else "") + ")"


class _Remote:
    """The policy in its process, as ``rollout.run_episode`` calls a policy: ``reset`` sends the episode's number,
    not the scene's seed; ``act`` sends only the observed info."""

    def __init__(self, process: PolicyProcess, limit: float):
        self.process, self.limit, self.episode, self.push = process, limit, -1, 0

    @property
    def where(self) -> str:
        return f"in episode {self.episode + 1}, push {self.push}"

    def reset(self, scene_seed=None):
        self.episode, self.push = self.episode + 1, 0
        self.process.reset(self.episode, self.limit, f"in episode {self.episode + 1}")

    def act(self, visual_state, info):
        self.push += 1
        return self.process.act(info, self.limit, self.where)


def grade_policy(file, scenes: int, seed_offset: int, *, policy_class: str | None = None,
                 action_time_limit: float = ACTION_TIME_LIMIT_S, load_time_limit: float = LOAD_TIME_LIMIT_S,
                 config: SingulationConfig | None = None, progress: bool = False) -> dict:
    """Grade the policy class of ``file`` on ``scenes`` grading scenes of ``seed_offset`` (``grading_seeds``),
    the policy in its own process (``PolicyProcess``), the world in this one.

    policy_class: the class to grade (None: the one class FILE defines with an ``act`` method); it is made with no
    arguments and must not declare ``uses_full_state``. action_time_limit: s, for each ``reset`` and ``act``;
    load_time_limit: s, for the import and the construction.
    Returns the grade: file (its name), file_sha256, policy (its ``name``), policy_class, scene_set "grading",
    seed_offset, episodes, ``evaluation.summarize``'s summary of this process's own records (success_rate and its
    Wilson ``success_ci``, terminal_counts, pushes, ...), total_pushes, the limits, slowest_call_s, seconds, the
    config, singlib_version and ``records`` (one per episode, in scene order). PolicyFileError (one line naming
    the file) for any problem of the file's.
    """
    config = config or SingulationConfig()
    if scenes < 1:
        raise ValueError(f"scenes must be >= 1, got {scenes}")
    for name, limit in (("action_time_limit", action_time_limit), ("load_time_limit", load_time_limit)):
        if not limit > 0:
            raise ValueError(f"{name} must be > 0 s, got {limit}")
    path = Path(file)
    if not path.exists():
        raise PolicyFileError(file, "no such file")
    if not path.is_file():
        raise PolicyFileError(file, "not a file (give the .py file that defines the policy class)")
    seeds = grading_seeds(scenes, seed_offset)
    start = time.perf_counter()
    env = SingulationEnv(config)
    with PolicyProcess(file, policy_class) as process:
        identity = process.start(load_time_limit)
        remote = _Remote(process, action_time_limit)
        records = [run_episode(env, remote, seed, record_heuristics=False)
                   for seed in tqdm(seeds, desc=f"grade {identity['name']}", unit="scene", disable=not progress)]
        slowest = process.slowest
    return {
        "kind": "singlib grade",
        "file": path.name,
        "file_sha256": sha256_file(path),
        "policy": identity["name"],
        "policy_class": identity["class"],
        "scene_set": "grading",
        "seed_offset": int(seed_offset),
        "episodes": scenes,
        **summarize(records),
        "total_pushes": sum(r["pushes"] for r in records),
        "action_time_limit_s": float(action_time_limit),
        "load_time_limit_s": float(load_time_limit),
        "slowest_call_s": slowest,
        "seconds": time.perf_counter() - start,
        "singlib_version": __version__,
        "config": config.to_dict(),
        "records": records,
    }


def format_grade(grade: dict) -> str:
    """The grade as a few lines: success with its Wilson interval, episodes, pushes, the failures by kind."""
    lo, hi = grade["success_ci"]
    counts = grade["terminal_counts"]
    successes = counts[Ending.SINGULATED]
    failures = ", ".join(f"{str(kind).replace('_', ' ')} {counts[kind]}" for kind in
                         (Ending.FELL, Ending.INVALID, Ending.MAX_STEPS))
    return "\n".join([
        f"grade of {grade['file']}: policy {grade['policy']!r} (class {grade['policy_class']}) on "
        f"{grade['episodes']} grading scenes (seed offset {grade['seed_offset']})",
        f"  success        {100 * grade['success_rate']:5.1f} %   95 % CI [{100 * lo:.1f}, {100 * hi:.1f}] "
        f"(Wilson), {successes} of {grade['episodes']} episodes",
        f"  pushes         {grade['total_pushes']} in all; {grade['mean_pushes']:.2f} +- {grade['std_pushes']:.2f} "
        "a success (mean +- std)",
        f"  failures       {grade['episodes'] - successes}: {failures}",
        f"  slowest call   {grade['slowest_call_s']:.2f} s (limit {grade['action_time_limit_s']:g} s); "
        f"time {grade['seconds']:.1f} s",
    ])


def save_grade(grade: dict, path) -> Path:
    """Write the grade as JSON atomically, its digest beside it."""
    return atomic_write_text(path, json_text(grade, indent=1), digest=True)
