"""The graders' machinery: an ``Exercise``, how a learner's function is run and compared, and what the learner sees.

The comparisons and the display of values are in ``compare``.

A learner's function runs on every case under a time limit, in a separate thread (``_call_with_time_limit``). The
alternatives fail somewhere: a timer signal (``signal.alarm``) exists on Unix only, and a subprocess cannot receive
a function defined in a notebook (functions are pickled by name, and a new process -- always spawned on Windows --
cannot import the kernel's ``__main__``). The grader waits at most the time limit for the thread, then stops
waiting, says which case took too long and asks the thread to stop (an asynchronous exception, raised in it at its
next Python instruction: a ``while True: pass`` stops at once, a long NumPy call or a ``time.sleep`` when it
returns; the thread is a daemon, so it never keeps Python from exiting). This works the same in a notebook kernel
and in a plain script, on Linux, macOS and Windows.

What the learner sees:

* a wrong value: an ``ExerciseFailed`` (an ``AssertionError``) with the input, the expected and the obtained value,
  what is wrong, and hints in steps -- the first failure gets a nudge, the formula comes after repeated failures or
  on request (``hint(name)``);
* an exception of the learner's code: that very exception, its traceback cut to the learner's own lines, with a
  note naming the case (no hint: nothing was compared);
* a function that takes too long: ``ExerciseFailed`` naming the case and the limit.

The grader's own frames never reach the learner: in IPython a custom display shows a ``GraderError`` as its
message alone and skips the frames marked ``__tracebackhide__`` in other tracebacks; in a plain script a
``sys.excepthook`` does the same (installed on the first failure, only where Python's default hook is in place).
"""

from __future__ import annotations

import contextlib
import copy
import ctypes
import functools
import importlib
import inspect
import io
import sys
import threading
import time
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ..files import short_error
from .compare import same, shares_memory, show

PASSED = "passed"
NOT_ATTEMPTED = "not attempted"
FAILED = "failed"
"""A wrong value (or a broken convention: a changed input, a wrong type)."""
RAISED = "raised"
"""The learner's function raised an exception."""
TIMED_OUT = "timed out"
PASSED_MARK = "✓"
"""The first character of the line a passing grader prints (``✓ <name>: <n> cases passed``)."""
NOT_ATTEMPTED_MARK = "○"
TIME_LIMIT = 2.0
"""Seconds the learner's function may take on one case (the library's answer takes milliseconds)."""
_RAISED = object()
"""Stands for the obtained value of a case on which the learner's function raised or took too long."""


class GraderError(Exception):
    """A message of the grader to the learner; shown as its message alone, without a traceback."""


class ExerciseFailed(GraderError, AssertionError):
    """The learner's function gave a wrong answer on a case, or took longer than the time limit."""


class CheckUsageError(GraderError, ValueError):
    """``check`` or ``hint`` was called wrongly (an unknown exercise, something that is not a function)."""


class Outcome(NamedTuple):
    """What a grader found: status (PASSED, NOT_ATTEMPTED, FAILED, RAISED, TIMED_OUT), the number of cases run, a
    message, for a failure the (arguments, expected, obtained) of the failing case, and the learner's exception
    (RAISED only; its traceback holds the learner's frames only)."""

    status: str
    cases: int
    message: str
    failing: tuple | None = None
    error: BaseException | None = None


@dataclass(frozen=True, eq=False)
class Exercise:
    """One graded exercise.

    name: the exercise's name, also the name of the learner's function and of its solution file.
    notebook: the notebook that holds it (its stem).
    statement: what the function computes and every convention the grader relies on, one line.
    arguments: the names of the function's arguments (to print an input).
    reference: the library's answer, called with the same arguments.
    make_cases: builds the list of argument tuples (deterministic).
    compare: (expected, obtained) -> None when they agree, else why not (one line).
    hints: the hints in steps: first a nudge toward what is wrong, the last one the formula.
    picture: optional (args, expected, obtained) -> matplotlib Figure, drawn on failure inside a notebook.
    keeps_inputs: the statement asks for new values: a function that changes its arguments in place, or returns
        arrays that share memory with them, fails.
    time_limit: seconds a case may take (TIME_LIMIT by default).
    """

    name: str
    notebook: str
    statement: str
    arguments: tuple[str, ...]
    reference: Callable
    make_cases: Callable[[], list[tuple]]
    compare: Callable[[Any, Any], str | None]
    hints: tuple[str, ...]
    picture: Callable | None = field(default=None, repr=False)
    keeps_inputs: bool = False
    time_limit: float = TIME_LIMIT

    @functools.cached_property
    def cases(self) -> list[tuple[tuple, Any]]:
        """(arguments, expected) of every case, built once."""
        return [(args, self.reference(*copy.deepcopy(args))) for args in self.make_cases()]

    def run(self, fn, time_limit: float | None = None) -> Outcome:
        """Grade ``fn`` without printing or raising (``check`` prints and raises).

        time_limit: seconds a case may take (default: the exercise's ``time_limit``).
        """
        if not callable(fn):
            raise CheckUsageError(f"{self.name}: check needs the function you wrote, got a {type(fn).__name__}")
        limit = self.time_limit if time_limit is None else float(time_limit)
        cases = self.cases
        for index, (args, expected) in enumerate(cases):
            given = copy.deepcopy(args)                # a copy: the learner may change the inputs in place
            status, obtained = _call_with_time_limit(fn, given, limit)
            if status == TIMED_OUT:
                return self._timeout(index, args, limit)
            if status == RAISED:
                if isinstance(obtained, NotImplementedError) and index == 0:
                    return Outcome(NOT_ATTEMPTED, 0, "the function still raises NotImplementedError")
                return self._raised(index, args, obtained)
            if obtained is None and expected is not None:
                if index == 0 and has_empty_body(fn):
                    return Outcome(NOT_ATTEMPTED, 0, "its body is still `...` or `pass`")
                return self._failure(index, args, expected, obtained,
                                     "your function returned None: did you forget `return` (or print the value "
                                     "instead of returning it)?")
            problem = self._problem(args, given, expected, obtained)
            if problem is not None:
                return self._failure(index, args, expected, obtained, problem)
        return Outcome(PASSED, len(cases), f"{len(cases)} cases passed")

    def passes(self, fn) -> bool:
        """True when ``fn`` passes every case (silent): a notebook cell can go on with it only then."""
        return self.run(fn).status == PASSED

    def check(self, fn, picture: bool | None = None, time_limit: float | None = None) -> None:
        """Grade ``fn``: print one line when it passes or is not attempted yet, else raise.

        A wrong value or a case that takes too long raises ``ExerciseFailed``; an exception of ``fn`` is raised
        again as itself, at the learner's line. picture: draw the expected and obtained values on failure (maps
        only); by default only in a notebook.
        """
        __tracebackhide__ = True     # a grader frame: IPython and _learner_traceback leave it out
        outcome = self.run(fn, time_limit)
        if outcome.status == PASSED:
            print(f"{PASSED_MARK} {self.name}: {outcome.message}")
            return
        if outcome.status == NOT_ATTEMPTED:
            print(f"{NOT_ATTEMPTED_MARK} {self.name}: not attempted yet ({outcome.message})")
            return
        _install_displays()
        if outcome.status == RAISED:
            raise outcome.error
        message = outcome.message
        if outcome.status == FAILED:
            _FAILURES[self.name] = _FAILURES.get(self.name, 0) + 1
            _HINTS_SHOWN[self.name] = max(_HINTS_SHOWN.get(self.name, 0), min(_FAILURES[self.name],
                                                                               len(self.hints)))
            message += "\n" + self.hint_text()
            if (_in_notebook() if picture is None else picture) and self.picture is not None:
                self._draw_failure(*outcome.failing)
        raise ExerciseFailed(message)

    def hint_text(self) -> str:
        """The hints shown so far (at least the first), and how to get the next one."""
        shown = max(1, _HINTS_SHOWN.get(self.name, 0))
        lines = [f"  hint {k + 1}/{len(self.hints)}: {text}" for k, text in enumerate(self.hints[:shown])]
        if shown < len(self.hints):
            lines.append(f"  (more help: hint({self.name!r}); the next failures show more)")
        return "\n".join(lines)

    # --- what a failing case says ---------------------------------------------------------------------
    def _problem(self, args, given, expected, obtained) -> str | None:
        """Why ``obtained`` is not accepted (None when it is): a broken convention, or the comparison's answer."""
        if self.keeps_inputs:
            for name, before, after in zip(self.arguments, args, given, strict=True):
                if not same(before, after):
                    return (f"it changed its argument {name} in place; the statement asks for new values and the "
                            f"arguments left as they were")
                if shares_memory(obtained, after):
                    return f"it returned arrays of its argument {name} itself; the statement asks for new arrays"
        try:
            return self.compare(expected, obtained)
        except Exception as error:            # the learner's value broke the comparison (its __eq__, a huge int)
            return f"could not compare: {short_error(error)}"

    def _inputs(self, args) -> str:
        return "\n".join(f"    {name} = {show(value, indent=8)}" for name, value in zip(self.arguments, args,
                                                                                        strict=True))

    def _failure(self, index, args, expected, obtained, problem) -> Outcome:
        message = (f"{self.name}: case {index + 1} of {len(self.cases)} is wrong.\n"
                   f"  input:\n{self._inputs(args)}\n"
                   f"  expected: {show(expected, indent=12)}\n"
                   f"  obtained: {show(obtained, indent=12)}\n"
                   f"  why:      {problem}")
        return Outcome(FAILED, index + 1, message, (args, expected, obtained))

    def _raised(self, index, args, error: BaseException) -> Outcome:
        note = (f"(raised by your {self.name} on case {index + 1} of {len(self.cases)}, nothing was compared; "
                f"the input:\n{self._inputs(args)})")
        with contextlib.suppress(AttributeError, TypeError):      # an exception that takes no notes: no note
            if note not in getattr(error, "__notes__", ()):
                error.add_note(note)
        message = f"{self.name}: your function raised {short_error(error)} on case {index + 1} of {len(self.cases)}"
        return Outcome(RAISED, index + 1, message, (args, None, _RAISED), error)

    def _timeout(self, index, args, limit: float) -> Outcome:
        message = (f"{self.name}: your function took longer than {limit:g} s on case {index + 1} of "
                   f"{len(self.cases)}; the grader stopped waiting (the library's answer takes milliseconds).\n"
                   f"  input:\n{self._inputs(args)}")
        return Outcome(TIMED_OUT, index + 1, message, (args, None, _RAISED))

    def _draw_failure(self, args, expected, obtained) -> None:
        if obtained is _RAISED:
            return
        try:
            figure = self.picture(args, expected, obtained)
        except Exception:                       # a value the picture cannot draw: the message says enough
            return
        if figure is None:
            return
        import matplotlib.pyplot as plt  # matplotlib only when a picture is drawn, inside a notebook
        # IPython is there whenever _in_notebook() is true; it is not a dependency of singlib itself.
        from IPython.display import Image, display
        png = io.BytesIO()
        figure.savefig(png, format="png", dpi=72)         # a PNG, whatever matplotlib backend the kernel uses
        plt.close(figure)
        display(Image(data=png.getvalue()))


# --------------------------------------------------------------------------- the registry, check and hint
_FAILURES: dict[str, int] = {}
"""Failed checks of each exercise in this process (a wrong value; exceptions and time-outs do not count)."""
_HINTS_SHOWN: dict[str, int] = {}
"""How many of each exercise's hint steps the learner has seen."""

CHAPTERS = ("ch02_maps", "ch05_autoencoder", "ch06_training", "ch08_statistics", "ch09_similarity", "ch10_power",
            "ch11_beyond")
"""The modules of ``singlib.exercises`` that hold the exercises, one per notebook, in the course's order. Each has
an ``EXERCISES`` list; a module is imported only when one of its exercises is asked for (the maps need no torch)."""


class Registry(Mapping):
    """Every exercise by name, in the order of the notebooks. A chapter's module is imported when one of its
    exercises is looked up (chapters in order, until the name is found) or when the registry is listed."""

    def __init__(self, package: str, chapters: tuple[str, ...]):
        self._package, self._pending, self._exercises = package, list(chapters), {}

    def _load_next(self) -> None:
        module = importlib.import_module(f"{self._package}.{self._pending.pop(0)}")
        for exercise in module.EXERCISES:
            self._exercises[exercise.name] = exercise

    def __getitem__(self, name: str) -> Exercise:
        while name not in self._exercises and self._pending:
            self._load_next()
        return self._exercises[name]

    def __contains__(self, name) -> bool:
        if not isinstance(name, str):
            return False
        try:
            self[name]
        except KeyError:
            return False
        return True

    def _load_all(self) -> dict:
        while self._pending:
            self._load_next()
        return self._exercises

    def __iter__(self):
        return iter(self._load_all())

    def __len__(self) -> int:
        return len(self._load_all())


EXERCISES = Registry("singlib.exercises", CHAPTERS)
"""Every exercise of the course by name, in the order of the notebooks."""


def _exercise(name) -> Exercise:
    """The exercise of that name; CheckUsageError (shown without a traceback) for anything else."""
    __tracebackhide__ = True     # a grader frame
    if not isinstance(name, str):
        problem = (f"the first argument is the exercise's name, a string such as 'es_angle'; got a "
                   f"{type(name).__name__}")
    elif name not in EXERCISES:
        problem = f"no exercise {name!r}; the exercises are {sorted(EXERCISES)}"
    else:
        return EXERCISES[name]
    _install_displays()
    raise CheckUsageError(problem)


def has_empty_body(fn) -> bool:
    """Whether a function's body is only a docstring, ``...`` or ``pass``: an untouched stub, not an attempt.

    Read from the function's code: such a body makes no call, reads no name and returns the constant None; any
    statement that does something (an assignment, a call, a print) shows in the code's names or bytecode length."""
    code = getattr(fn, "__code__", None)
    if code is None:
        return False
    stub = (lambda *args: None).__code__                        # the shape of a body that does nothing
    arguments = (code.co_argcount + code.co_kwonlyargcount + bool(code.co_flags & inspect.CO_VARARGS)
                 + bool(code.co_flags & inspect.CO_VARKEYWORDS))
    return not code.co_names and not code.co_varnames[arguments:] and len(code.co_code) <= len(stub.co_code)


def check(name: str, fn, picture: bool | None = None, time_limit: float | None = None) -> None:
    """Grade the learner's function ``fn`` of the exercise ``name`` (``Exercise.check``)."""
    __tracebackhide__ = True     # a grader frame
    _exercise(name).check(fn, picture, time_limit)


def hint(name: str, all_steps: bool = False) -> None:
    """Print the next hint step of an exercise (every step with all_steps=True), the formula last."""
    __tracebackhide__ = True     # a grader frame
    exercise = _exercise(name)
    shown = len(exercise.hints) if all_steps else min(_HINTS_SHOWN.get(name, 0) + 1, len(exercise.hints))
    _HINTS_SHOWN[name] = max(shown, _HINTS_SHOWN.get(name, 0))
    print(f"{exercise.name}:\n{exercise.hint_text()}")


# --------------------------------------------------------------------------- running the learner's function
class _Abandoned(BaseException):
    """Raised inside a learner's function that ran past its time limit, to stop it."""


def _call_with_time_limit(fn, args: tuple, seconds: float) -> tuple[str, Any]:
    """(PASSED, value), (RAISED, the exception, its traceback cut to the learner's frames) or (TIMED_OUT, None)."""
    result = {}

    def run():
        try:
            with np.errstate(all="ignore"):
                result["value"] = fn(*args)
        except _Abandoned:
            pass
        except BaseException as error:                   # SystemExit, too: the learner's exit() is an answer
            result["error"] = error.with_traceback(error.__traceback__.tb_next)   # drop this frame

    worker = threading.Thread(target=run, name="singlib grader: learner's function", daemon=True)
    worker.start()
    try:
        worker.join(seconds)
        timed_out = worker.is_alive()
    finally:                                             # also when the learner interrupts the kernel
        if worker.is_alive():
            _stop(worker)
    if timed_out:
        return TIMED_OUT, None
    if "error" in result:
        return RAISED, result["error"]
    return PASSED, result.get("value")


def _stop(worker: threading.Thread) -> None:
    """Ask a thread to stop: _Abandoned is raised in it at its next Python instruction (CPython's C API)."""
    with contextlib.suppress(AttributeError, OSError):   # another Python: the daemon thread runs on, unwaited
        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(worker.ident), ctypes.py_object(_Abandoned))
    time.sleep(0.01)                                     # most stop at once: let it go before the next case


# --------------------------------------------------------------------------- what reaches the learner
def _hidden(frame) -> bool:
    return bool(frame.f_locals.get("__tracebackhide__", False)) or frame.f_globals.get("__name__", "").startswith(
        "singlib.exercises")


def _learner_traceback(tb):
    """The traceback without the grader's frames."""
    frames = []
    while tb is not None:
        if not _hidden(tb.tb_frame):
            frames.append(tb)
        tb = tb.tb_next
    rebuilt = None
    for entry in reversed(frames):
        rebuilt = types.TracebackType(rebuilt, entry.tb_frame, entry.tb_lasti, entry.tb_lineno)
    return rebuilt


def _learner_excepthook(etype, value, tb):
    """sys.excepthook of a plain script: a GraderError as its message, other errors without the grader's frames."""
    if isinstance(value, GraderError):
        print(f"{etype.__name__}: {value}", file=sys.stderr)
        return
    trimmed = _learner_traceback(tb)
    sys.__excepthook__(etype, value.with_traceback(trimmed), trimmed)   # Python prints value.__traceback__


def _ipython_grader_display(shell, etype, value, tb, tb_offset=None):
    """IPython's display of a GraderError: its message, no traceback."""
    structured = [f"{etype.__name__}: {value}"]
    shell._showtraceback(etype, value, structured)
    return structured


def _install_displays() -> None:
    """Show the learner no grader frames from now on: IPython's custom display or the script's excepthook."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    if shell is not None:
        if not shell.custom_exceptions:                  # only where nobody else has set one
            shell.set_custom_exc((GraderError,), _ipython_grader_display)
    elif sys.excepthook is sys.__excepthook__:
        sys.excepthook = _learner_excepthook


def _in_notebook() -> bool:
    """True inside a Jupyter kernel (an IPython shell with a kernel), without importing IPython."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    return shell is not None and hasattr(shell, "kernel")
