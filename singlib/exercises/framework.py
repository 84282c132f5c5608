"""The graders' machinery: an ``Exercise``, how a learner's function is run and judged, and what the learner sees.

How values are read, shown and compared is in ``compare``, the mistakes a grader recognises in ``mistakes``. One
policy holds for every exercise (docs/course.md, "How the graders judge an answer"):

* numbers within one tolerance whatever their precision (float32 passes), any array-like where an array is asked
  for, exact ints and bools where the statement uses an index or a truth value (``compare``);
* the arguments stay as they were, and no returned array is an argument or a view of it;
* one time limit a case, for calling the learner's function and for reading its answer (converting, comparing and
  showing it: an answer whose ``__array__`` or ``__eq__`` never ends is stopped too);
* hints in steps, at least ``MIN_HINT_STEPS``: the first follows the mistake made (a unit slip, a changed input, a
  known wrong formula), each failed check shows one more, and the last, the formula, comes only after as many
  failed checks as there are steps or with ``hint(name, all_steps=True)``;
* the references are singlib's own functions, bound when ``singlib.exercises`` is imported (the two chapters that
  need torch when one of their exercises is first asked for) and checked before every grading, so that
  ``singlib.heuristics.limits_distance_map = something`` changes nothing the graders compare with.

A learner's function runs on every case in a separate thread (``_call_with_time_limit``). The alternatives fail
somewhere: a timer signal (``signal.alarm``) exists on Unix only, and a subprocess cannot receive a function defined
in a notebook (functions are pickled by name, and a new process -- always spawned on Windows -- cannot import the
kernel's ``__main__``). The grader waits at most the time limit for the thread, then stops waiting, says which case
took too long and asks the thread to stop (an asynchronous exception, raised in it at its next Python instruction:
a ``while True: pass`` stops at once, a long NumPy call or a ``time.sleep`` when it returns; the thread is a daemon,
so it never keeps Python from exiting). This works the same in a notebook kernel and in a plain script, on Linux,
macOS and Windows.

What the learner sees:

* a wrong value: an ``ExerciseFailed`` (an ``AssertionError``) that leads with what is wrong, then shows the input,
  the expected and the obtained value and the hint steps so far;
* an exception of the learner's code: that very exception, its traceback cut to the learner's own lines, with a
  note naming the case (no hint: nothing was compared); an exception that asks Python to stop (``SystemExit``,
  ``KeyboardInterrupt`` raised by the learner's code) becomes an ``ExerciseFailed`` that names it, so that it
  neither ends the script nor looks like the stop button;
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
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..files import short_error
from .compare import compare_numbers, read_array, same, shares_memory, show
from .mistakes import UNIT_SLIPS, Mistake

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
"""Seconds one case may take: calling the learner's function and reading its answer (the library takes
milliseconds)."""
MIN_HINT_STEPS = 3
"""Every exercise has at least this many hint steps, the formula last."""
SINGLIB = Path(__file__).resolve().parents[1]
"""The folder of singlib's own modules: a reference must be a function defined in one of them."""
_RAISED = object()
"""Stands for the obtained value of a case on which the learner's function raised or took too long."""

RETURNED_NONE = ("your function returned None: did you forget `return` (or print the value instead of returning "
                 "it)?")
RETURN_STEP = "end the function with `return` and the value: a value printed, or left in a variable, is not returned."
NEW_VALUES_STEP = ("compute new values instead of writing into the arguments: `y = x * 2` makes a new array, "
                   "`x *= 2`, `x[...] = ...` and `x.fill(...)` change the caller's; `np.array(x)` copies.")


class GraderError(Exception):
    """A message of the grader to the learner; shown as its message alone, without a traceback."""


class ExerciseFailed(GraderError, AssertionError):
    """The learner's function gave a wrong answer on a case, took longer than the time limit, or asked Python to
    stop (raised SystemExit or KeyboardInterrupt itself)."""


class CheckUsageError(GraderError, ValueError):
    """``check`` or ``hint`` was called wrongly (an unknown exercise, something that is not a function)."""


class ReferenceReplaced(GraderError):
    """A function of singlib that a grader compares with is not singlib's own: it was replaced (assigned to)
    before ``singlib.exercises`` bound it, so the grader has nothing true to compare with."""


class Outcome(NamedTuple):
    """What a grader found: status (PASSED, NOT_ATTEMPTED, FAILED, RAISED, TIMED_OUT), the number of cases run, a
    message, for a failure the (arguments, expected, obtained) of the failing case, the learner's exception (RAISED
    only; its traceback holds the learner's frames only), the first hint step the mistake calls for (FAILED; None:
    the exercise's own first step) and the obtained value as a float array, read within the time limit (what a
    picture draws; None when it is not numbers)."""

    status: str
    cases: int
    message: str
    failing: tuple | None = None
    error: BaseException | None = None
    first_step: str | None = None
    obtained_array: np.ndarray | None = None


@dataclass(frozen=True)
class LibraryFunction:
    """A function of singlib that a grader compares with, bound (looked up once) when its chapter is imported: a
    later ``singlib.<module>.<name> = something`` does not change it. Calling it calls the function."""

    module: str
    name: str
    function: Callable

    def __call__(self, *args, **kwargs):
        return self.function(*args, **kwargs)

    def replacement(self) -> str | None:
        """None when the bound function is singlib's own of that name; else what is bound instead, in words."""
        function = inspect.unwrap(self.function)
        code = getattr(function, "__code__", None)
        if (code is not None and getattr(function, "__name__", None) == self.name
                and Path(code.co_filename).resolve().is_relative_to(SINGLIB)):
            return None
        where = getattr(function, "__module__", None) or "no module"
        return f"{getattr(function, '__qualname__', type(function).__name__)} of {where}"


def bind(module: types.ModuleType, name: str) -> LibraryFunction:
    """singlib's function ``module.name`` as it is now (a chapter binds its references with it, on import)."""
    return LibraryFunction(module.__name__, name, getattr(module, name))


class _Verdict(NamedTuple):
    """What the worker thread found about one case's answer (read and judged within the time limit)."""

    status: str                                  # PASSED, NOT_ATTEMPTED or FAILED
    why: str = ""                                # what is wrong, or why the function counts as not attempted
    first_step: str | None = None                # the first hint step the mistake calls for
    obtained: Any = None                         # the obtained value itself
    obtained_text: str = ""                      # the obtained value as shown
    obtained_array: np.ndarray | None = None     # the obtained value as numbers, for a picture


@dataclass
class _Attempt:
    """One case under way in the worker thread: whether the learner's function has returned (then its answer is
    being read)."""

    returned: bool = False


@dataclass
class _Progress:
    """What the learner has seen of one exercise in this process."""

    failures: int = 0                 # failed checks (a wrong value; exceptions and time-outs do not count)
    shown: int = 0                    # hint steps seen
    first_step: str | None = None     # the first step the latest mistake called for (None: the exercise's own)


@dataclass(frozen=True, eq=False)
class Exercise:
    """One graded exercise.

    name: the exercise's name, also the name of the learner's function and of its solution file.
    notebook: the notebook that holds it (its stem).
    statement: what the function computes and every convention the grader relies on, one line.
    arguments: the names of the function's arguments (to print an input).
    reference: the library's answer, called with the same arguments: a ``LibraryFunction`` (``bind``), or a thin
        wrapper of the chapter that calls the ``LibraryFunction``s listed in ``library``.
    make_cases: builds the list of argument tuples (deterministic).
    compare: (expected, obtained) -> None when they agree, else why not (one line); from ``compare``.
    hints: the hint steps (at least MIN_HINT_STEPS): first a nudge toward what is wrong, the last one the formula.
    picture: optional (args, expected, obtained) -> matplotlib Figure, drawn on failure inside a notebook.
    time_limit: seconds a case may take (TIME_LIMIT by default).
    library: the singlib functions a wrapper reference calls (each a ``LibraryFunction``).
    mistakes: the known wrong answers this grader recognises (after the unit slips), each with its why and its
        first hint step.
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
    time_limit: float = TIME_LIMIT
    library: tuple[LibraryFunction, ...] = ()
    mistakes: tuple[Mistake, ...] = ()

    def __post_init__(self):
        if len(self.hints) < MIN_HINT_STEPS:
            raise ValueError(f"{self.name}: {len(self.hints)} hint steps, every exercise has at least "
                             f"{MIN_HINT_STEPS}")
        if not self.library_functions:
            raise ValueError(f"{self.name}: its reference calls no bound singlib function (bind)")

    @property
    def library_functions(self) -> tuple[LibraryFunction, ...]:
        """The singlib functions this grader compares with: the reference itself, or those its wrapper calls."""
        return tuple(f for f in (self.reference, *self.library) if isinstance(f, LibraryFunction))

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
        self._refuse_replaced_references()
        limit = self.time_limit if time_limit is None else float(time_limit)
        cases = self.cases
        for index, (args, expected) in enumerate(cases):
            attempt = _Attempt()
            status, found = _call_with_time_limit(functools.partial(self._judge, index, fn, args, expected, attempt),
                                                  limit)
            if status == TIMED_OUT:
                return self._timeout(index, args, limit, attempt.returned)
            if status == RAISED:
                if isinstance(found, NotImplementedError) and index == 0:
                    return Outcome(NOT_ATTEMPTED, 0, "the function still raises NotImplementedError")
                return self._raised(index, args, found)
            if found.status == NOT_ATTEMPTED:
                return Outcome(NOT_ATTEMPTED, 0, found.why)
            if found.status == FAILED:
                return self._failure(index, args, expected, found)
        return Outcome(PASSED, len(cases), f"{len(cases)} cases passed")

    def passes(self, fn) -> bool:
        """True when ``fn`` passes every case (silent): a notebook cell can go on with it only then."""
        return self.run(fn).status == PASSED

    def check(self, fn, picture: bool | None = None, time_limit: float | None = None) -> None:
        """Grade ``fn``: print one line when it passes or is not attempted yet, else raise.

        A wrong value, a case that takes too long or a SystemExit / KeyboardInterrupt of ``fn`` raises
        ``ExerciseFailed``; another exception of ``fn`` is raised again as itself, at the learner's line.
        picture: draw the expected and obtained values on failure (maps only); by default only in a notebook.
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
            if isinstance(outcome.error, Exception):
                raise outcome.error
            raise ExerciseFailed(outcome.message) from outcome.error     # SystemExit, KeyboardInterrupt: named
        message = outcome.message
        if outcome.status == FAILED:
            progress = _PROGRESS.setdefault(self.name, _Progress())
            progress.failures += 1
            progress.first_step = outcome.first_step
            progress.shown = max(progress.shown, min(progress.failures, len(self.hints)))
            message += "\n" + self.hint_text()
            if (_in_notebook() if picture is None else picture) and self.picture is not None:
                self._draw_failure(outcome.failing[0], outcome.failing[1], outcome.obtained_array)
        raise ExerciseFailed(message)

    def steps(self, first_step: str | None = None) -> tuple[str, ...]:
        """The hint steps: the one the mistake made calls for first (by default the exercise's own nudge), then
        the exercise's further steps, the formula last."""
        return (first_step or self.hints[0], *self.hints[1:])

    def hint_text(self) -> str:
        """The hint steps shown so far (at least the first), and how to get the next one."""
        progress = _PROGRESS.get(self.name, _Progress())
        steps = self.steps(progress.first_step)
        shown = max(1, progress.shown)
        lines = [f"  hint {k + 1}/{len(steps)}: {text}" for k, text in enumerate(steps[:shown])]
        if shown < len(steps) - 1:
            lines.append(f"  (the next step: hint({self.name!r}); every step, the formula last: "
                         f"hint({self.name!r}, all_steps=True))")
        elif shown < len(steps):
            lines.append(f"  (the last step, the formula: hint({self.name!r}, all_steps=True))")
        return "\n".join(lines)

    # --- judging one case (in the worker thread, under the time limit) -----------------------------------
    def _judge(self, index: int, fn, args: tuple, expected, attempt: _Attempt) -> _Verdict:
        """Call ``fn`` on a copy of the case's arguments and judge its answer."""
        given = copy.deepcopy(args)                # a copy: the grader's own inputs stay as they are
        obtained = fn(*given)
        attempt.returned = True
        if obtained is None and expected is not None and index == 0 and has_empty_body(fn):
            return _Verdict(NOT_ATTEMPTED, "its body is still `...` or `pass`")
        try:
            why, first_step = self._problem(args, given, expected, obtained)
        except Exception as error:            # the learner's value broke the comparison (its __eq__, a huge int)
            why, first_step = f"could not compare: {short_error(error)}", None
        if why is None:
            return _Verdict(PASSED)
        as_numbers = None if obtained is None else read_array(obtained)[0]
        return _Verdict(FAILED, why, first_step, obtained, show(obtained, indent=12), as_numbers)

    def _problem(self, args, given, expected, obtained) -> tuple[str | None, str | None]:
        """(why ``obtained`` is not accepted, the first hint step that calls for), or (None, None) when it is."""
        if obtained is None and expected is not None:
            return RETURNED_NONE, RETURN_STEP
        for name, before, after in zip(self.arguments, args, given, strict=True):
            if not same(before, after):
                return (f"it changed its argument {name} in place; every exercise leaves its arguments as they "
                        f"were"), NEW_VALUES_STEP
            if shares_memory(obtained, after):
                return (f"it returned its argument {name} itself (or a view of it); every exercise returns new "
                        f"arrays"), NEW_VALUES_STEP
        why = self.compare(expected, obtained)
        if why is None:
            return None, None
        mistake = self._mistake(args, expected, obtained)
        return (why, None) if mistake is None else (mistake.why, mistake.hint)

    def _mistake(self, args, expected, obtained) -> Mistake | None:
        """The first known mistake that ``obtained`` is (the unit slips first), or None; None too when its values
        are right and only their kind is wrong (3.0 for an index: the comparison says so)."""
        with contextlib.suppress(Exception):
            if compare_numbers(expected, obtained) is None:
                return None
        for mistake in (*UNIT_SLIPS, *self.mistakes):
            try:
                if mistake.answer is not None:
                    found = self.compare(mistake.answer(*copy.deepcopy(args)), obtained) is None
                else:
                    found = bool(mistake.looks_like(args, expected, obtained))
            except Exception:                  # a value this mistake cannot be told on is not this mistake
                found = False
            if found:
                return mistake
        return None

    def _refuse_replaced_references(self) -> None:
        """ReferenceReplaced when a function this grader compares with is not singlib's own."""
        for function in self.library_functions:
            replacement = function.replacement()
            if replacement is not None:
                _install_displays()
                raise ReferenceReplaced(
                    f"{self.name}: the grader cannot run: {function.module}.{function.name} is not singlib's own "
                    f"function but {replacement}, assigned before singlib.exercises was imported; restart the kernel "
                    f"(or the script) and leave singlib's names as they are")

    # --- what a failing case says ---------------------------------------------------------------------
    def _inputs(self, args) -> str:
        return "\n".join(f"    {name} = {show(value, indent=8)}" for name, value in zip(self.arguments, args,
                                                                                        strict=True))

    def _failure(self, index, args, expected, verdict: _Verdict) -> Outcome:
        message = (f"{self.name}: case {index + 1} of {len(self.cases)} is wrong.\n"
                   f"  why:      {verdict.why}\n"
                   f"  input:\n{self._inputs(args)}\n"
                   f"  expected: {show(expected, indent=12)}\n"
                   f"  obtained: {verdict.obtained_text}")
        return Outcome(FAILED, index + 1, message, (args, expected, verdict.obtained), None,
                       verdict.first_step, verdict.obtained_array)

    def _raised(self, index, args, error: BaseException) -> Outcome:
        where = f"on case {index + 1} of {len(self.cases)}"
        raised = short_error(error).removesuffix(": ")                # an exception without a message: its name
        if not isinstance(error, Exception):           # SystemExit, KeyboardInterrupt: they would stop Python
            message = (f"{self.name}: your function raised {raised} {where}: {_stops_python(error)}\n"
                       f"  input:\n{self._inputs(args)}")
            return Outcome(RAISED, index + 1, message, (args, None, _RAISED), error)
        note = (f"(raised by your {self.name} {where}, nothing was compared; the input:\n{self._inputs(args)})")
        with contextlib.suppress(AttributeError, TypeError):      # an exception that takes no notes: no note
            if note not in getattr(error, "__notes__", ()):
                error.add_note(note)
        message = f"{self.name}: your function raised {raised} {where}"
        return Outcome(RAISED, index + 1, message, (args, None, _RAISED), error)

    def _timeout(self, index, args, limit: float, returned: bool) -> Outcome:
        where = f"on case {index + 1} of {len(self.cases)}"
        if returned:
            what = (f"reading your function's answer (converting and comparing it) took longer than {limit:g} s "
                    f"{where}; the grader stopped waiting (does the value it returns compute in its __array__, "
                    f"__float__, __eq__ or __repr__?)")
        else:
            what = (f"your function took longer than {limit:g} s {where}; the grader stopped waiting (the "
                    f"library's answer takes milliseconds)")
        message = f"{self.name}: {what}.\n  input:\n{self._inputs(args)}"
        return Outcome(TIMED_OUT, index + 1, message, (args, None, _RAISED))

    def _draw_failure(self, args, expected, obtained_array) -> None:
        """Show the picture of a failing case, drawn from the answer as read within the time limit."""
        if obtained_array is None:
            return
        try:
            figure = self.picture(args, expected, obtained_array)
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


def _stops_python(error: BaseException) -> str:
    """What a BaseException that is not an Exception means in a learner's function, and what to do instead."""
    if isinstance(error, SystemExit):
        return "exit() and sys.exit() ask Python to stop; return the answer instead"
    if isinstance(error, KeyboardInterrupt):
        return "your code raised it itself (nobody pressed stop); return the answer instead"
    return "it is a BaseException, which asks Python to stop; raise an Exception or return the answer instead"


# --------------------------------------------------------------------------- the registry, check and hint
_PROGRESS: dict[str, _Progress] = {}
"""What the learner has seen of each exercise in this process (failures, hint steps)."""

CHAPTERS = ("ch02_maps", "ch05_autoencoder", "ch06_training", "ch08_statistics", "ch09_similarity", "ch10_power",
            "ch11_beyond")
"""The modules of ``singlib.exercises`` that hold the exercises, one per notebook, in the course's order. Each has
an ``EXERCISES`` list."""
TORCH_CHAPTERS = ("ch05_autoencoder", "ch06_training")
"""The chapters whose references import torch: imported (their references bound) when one of their exercises is
first asked for, so that the others, imported with ``singlib.exercises``, run without torch."""


class Registry(Mapping):
    """Every exercise by name, in the order of the notebooks. ``import_chapters`` imports chapters at once; a chapter
    not imported yet is imported when one of its exercises is looked up (chapters in order, until the name is
    found) or when the registry is listed."""

    def __init__(self, package: str, chapters: tuple[str, ...]):
        self._package = package
        self._chapters: dict[str, dict[str, Exercise] | None] = dict.fromkeys(chapters)   # None: not imported

    def import_chapters(self, chapters: Iterable[str]) -> None:
        for chapter in chapters:
            self._chapter(chapter)

    def _chapter(self, chapter: str) -> dict[str, Exercise]:
        if self._chapters[chapter] is None:
            module = importlib.import_module(f"{self._package}.{chapter}")
            self._chapters[chapter] = {exercise.name: exercise for exercise in module.EXERCISES}
        return self._chapters[chapter]

    def __getitem__(self, name: str) -> Exercise:
        for exercises in self._chapters.values():               # the chapters imported already
            if exercises is not None and name in exercises:
                return exercises[name]
        for chapter, exercises in self._chapters.items():
            if exercises is None and name in self._chapter(chapter):
                return self._chapters[chapter][name]
        raise KeyError(name)

    def __contains__(self, name) -> bool:
        if not isinstance(name, str):
            return False
        try:
            self[name]
        except KeyError:
            return False
        return True

    def _all(self) -> dict[str, Exercise]:
        return {name: exercise for chapter in self._chapters for name, exercise in self._chapter(chapter).items()}

    def __iter__(self):
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())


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
    """Print the hint steps of an exercise up to the next one, short of the last step (the formula); every step,
    the formula included, with all_steps=True."""
    __tracebackhide__ = True     # a grader frame
    exercise = _exercise(name)
    progress = _PROGRESS.setdefault(name, _Progress())
    steps = len(exercise.hints)
    progress.shown = max(progress.shown, steps if all_steps else min(progress.shown + 1, steps - 1))
    print(f"{exercise.name}:\n{exercise.hint_text()}")


# --------------------------------------------------------------------------- running the learner's function
class _Abandoned(BaseException):
    """Raised inside a learner's function that ran past its time limit, to stop it."""


def _call_with_time_limit(task: Callable[[], Any], seconds: float) -> tuple[str, Any]:
    """Run ``task`` in a worker thread: (PASSED, its value), (RAISED, the exception, its traceback cut to the
    learner's frames) or (TIMED_OUT, None)."""
    result = {}

    def run():
        try:
            with np.errstate(all="ignore"):
                result["value"] = task()
        except _Abandoned:
            pass
        except BaseException as error:                   # SystemExit, too: the learner's exit() is an answer
            result["error"] = error.with_traceback(_learner_traceback(error.__traceback__))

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
