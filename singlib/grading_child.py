"""The policy's side of ``singlib grade-policy``: a process that holds the learner's policy and nothing of the world.

``singlib.grading`` starts this file as a script (``python grading_child.py FILE [CLASS]``), never as
``singlib.grading_child``: it imports only the standard library and NumPy, so the process holds no env, no
simulator and no scene seed, only what the learner's own file imports and builds. Observations come in on stdin and
actions go out on a copy of stdout; the learner's ``print`` goes to stderr and ``input()`` reads nothing.

The protocol, one message a frame (4 bytes, big-endian length, then the payload):

* parent -> child: a pickle of ``{"op": "reset", "seed": int}``, ``{"op": "act", "info": {...}}`` (the observed
  info: ``visual_state`` (128, 128) float32, ``heightmap`` (128, 128) float32 m, ``target_mask`` (128, 128) bool,
  ``edge_distances`` (4,) float32, ``pushes``, ``push``, ``terminal``) or ``{"op": "stop"}``. The parent is
  trusted, so the child may unpickle what it sends;
* child -> parent: JSON only (the parent never unpickles what the learner's process sends): first
  ``{"ready": {"name": str, "class": str}}`` or ``{"error": str}``; then for each message ``{"ok": true}``
  (reset), ``{"action": [a0, a1]}`` (act) or ``{"error": str}``, one line naming the problem.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import pickle
import struct
import sys
import traceback
from pathlib import Path

import numpy as np

HEADER_FORMAT = ">I"
"""A frame's header (``struct`` format): the payload's length in bytes, big-endian, 4 bytes."""
HEADER_SIZE = struct.calcsize(HEADER_FORMAT)
MODULE_NAME = "graded_policy"
"""The name the learner's file is imported under."""


def read_frame(stream) -> bytes | None:
    """One frame's payload from a binary stream; None at the end of the stream."""
    header = _read_exactly(stream, HEADER_SIZE)
    if header is None:
        return None
    payload = _read_exactly(stream, struct.unpack(HEADER_FORMAT, header)[0])
    if payload is None:
        return None
    return payload


def _read_exactly(stream, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = stream.read(left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def write_frame(stream, payload: bytes) -> None:
    """Write one frame (header and payload) and flush."""
    stream.write(struct.pack(HEADER_FORMAT, len(payload)) + payload)
    stream.flush()


class ObservedOnly(dict):
    """The info a graded policy gets: the camera's maps, the edges, its own last push; a missing key says so."""

    def __missing__(self, key):
        raise KeyError(f"info[{key!r}]: singlib grade-policy gives a policy only {sorted(self)} (what the robot "
                       "observes); the simulator's state is not in this process")


def _where(error: BaseException, path: Path) -> str:
    """' (line N)' of the innermost frame of the learner's file in the error's traceback, or ''."""
    lines = [frame.lineno for frame in traceback.extract_tb(error.__traceback__)
             if Path(frame.filename).resolve() == path]
    return f" (line {lines[-1]})" if lines else ""


def _described(what: str, error: BaseException, path: Path) -> str:
    message = " ".join(str(error).split())
    message = message if len(message) <= 300 else message[:300] + " ..."
    return f"{what} raised {type(error).__name__}" + (f": {message}" if message else "") + _where(error, path)


class LoadError(Exception):
    """The learner's file gives no usable policy; the message is one line."""


def load_policy(path: Path, class_name: str | None):
    """Import the file, find its policy class (``class_name``, or the one class it defines with an ``act``
    method), make an instance with no arguments; LoadError with one line otherwise."""
    try:
        source = path.read_bytes()
        compile(source, str(path), "exec")
    except SyntaxError as error:
        raise LoadError(f"syntax error at line {error.lineno}: {error.msg}") from None
    except (OSError, ValueError) as error:
        raise LoadError(f"cannot be read as Python: {error}") from None
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[MODULE_NAME] = module
    try:
        spec.loader.exec_module(module)
    except BaseException as error:              # SystemExit and KeyboardInterrupt from the file are its own too
        raise LoadError(_described("importing it", error, path)) from None
    classes = {name: value for name, value in vars(module).items()
               if isinstance(value, type) and value.__module__ == MODULE_NAME and callable(getattr(value, "act", None))}
    if class_name is not None:
        if class_name not in classes:
            found = f"it defines {', '.join(sorted(classes))}" if classes else "it defines no policy class"
            raise LoadError(f"no policy class {class_name!r} (a class with an act method); {found}")
        chosen = classes[class_name]
    elif len(classes) == 1:
        chosen = next(iter(classes.values()))
    elif classes:
        raise LoadError(f"it defines several policy classes ({', '.join(sorted(classes))}): name one with "
                        "--policy-class")
    else:
        raise LoadError("it defines no policy class (a class with an act(visual_state, info) method)")
    try:
        policy = chosen()
    except BaseException as error:
        raise LoadError(_described(f"{chosen.__name__}()", error, path)) from None
    if not callable(getattr(policy, "reset", None)):
        raise LoadError(f"{chosen.__name__} has no reset(seed) method (see singlib.policies.Policy)")
    name = getattr(policy, "name", None)
    if not isinstance(name, str) or not name.strip():
        raise LoadError(f"{chosen.__name__} needs a name: a class attribute name = '...' (it labels the grade)")
    if getattr(policy, "uses_full_state", False):
        raise LoadError(f"{chosen.__name__} declares uses_full_state = True; singlib grade-policy grades a policy "
                        "on what the robot observes only")
    return policy, {"name": name[:80], "class": chosen.__name__}


class BadAction(Exception):
    """act() returned something that is not a push; the message is one line."""


def checked_action(value) -> list[float]:
    """The action as two floats in [-1, 1]; BadAction with one line otherwise."""
    action = np.asarray(value, dtype=float)
    if action.shape != (2,):
        raise BadAction(f"act() must return two numbers (a0, a1), it returned shape {action.shape}")
    numbers = [float(a) for a in action]
    if not all(math.isfinite(a) and -1 <= a <= 1 for a in numbers):
        raise BadAction(f"act() must return numbers in [-1, 1], it returned {numbers}")
    return numbers


def serve(policy, path: Path, requests, replies) -> None:
    """Answer the parent's messages until it says stop or the stream ends."""
    while True:
        payload = read_frame(requests)
        if payload is None:
            return
        message = pickle.loads(payload)
        if message["op"] == "stop":
            return
        try:
            if message["op"] == "reset":
                policy.reset(message["seed"])
                reply = {"ok": True}
            else:
                info = ObservedOnly(message["info"])
                returned = policy.act(info["visual_state"], info)
                try:
                    reply = {"action": checked_action(returned)}
                except (TypeError, ValueError) as error:      # not numbers at all: a str, None, a dict
                    reply = {"error": f"act() must return two numbers (a0, a1), it returned "
                                      f"{type(returned).__name__} ({type(error).__name__}: {error})"[:400]}
        except BadAction as error:
            reply = {"error": str(error)}
        except BaseException as error:          # the policy's own: SystemExit, KeyboardInterrupt included
            reply = {"error": _described(f"{message['op']}()", error, path)}
        write_frame(replies, json.dumps(reply).encode("utf-8"))


def main(argv: list[str]) -> int:
    """``grading_child.py FILE [CLASS]``: load the policy, say ready (or why not), then serve."""
    # The protocol keeps its own copies of stdin and stdout; the learner's code sees an empty stdin and writes its
    # output to stderr, so neither can read or garble a message.
    requests = os.fdopen(os.dup(0), "rb", buffering=0)
    replies = os.fdopen(os.dup(1), "wb", buffering=0)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(2, 1)
    os.close(null)
    sys.stdout = sys.stderr
    path = Path(argv[0]).resolve()
    here = str(Path(__file__).resolve().parent)
    sys.path[:] = [p for p in sys.path if p and Path(p).resolve() != Path(here)]   # no singlib/ module as top-level
    sys.path.insert(0, str(path.parent))        # modules beside the learner's file import as they do there
    try:
        policy, identity = load_policy(path, argv[1] if len(argv) > 1 else None)
    except LoadError as error:
        write_frame(replies, json.dumps({"error": str(error)}).encode("utf-8"))
        return 0
    write_frame(replies, json.dumps({"ready": identity}).encode("utf-8"))
    serve(policy, path, requests, replies)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
