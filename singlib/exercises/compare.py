"""How the graders read, show and compare values: one rule for every exercise, and never an exception on an odd
value of the learner.

The rule (docs/course.md, "How the graders judge an answer"):

* a real number is read as a float whatever its type or precision (a Python float or int, NumPy float32 or
  float64, a 0-d array, a one-number torch tensor) and accepted within ``TOLERANCE`` of the expected one:
  ABSOLUTE_TOLERANCE + RELATIVE_TOLERANCE * |expected|, loose enough for float32 arithmetic (about seven
  significant digits), far tighter than any mistake of the course;
* an array, a pair of numbers or a list of arrays may be any array-like (a NumPy array, a list, a tuple, a torch
  tensor) of the expected shape: the graders read it with ``np.asarray``;
* what the statement uses as an index or a truth value is compared exactly and must be of that kind: an int (Python
  or NumPy) for an index, a bool (Python or NumPy) for True or False -- 3.0 is no index, 1 is not True;
* an angle is accepted when it is the same direction (equal modulo 2 pi) within the same tolerance.

``show`` prints any value in a few lines (a value whose repr raises is named by its type); the compare functions
take (expected, obtained) and return None when they agree, else one line saying why not -- "could not compare: ..."
when the obtained value cannot even be read as what the statement asks for (10**400 as an array, a list of strings).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ..files import short_error
from ..geometry import Box

ABSOLUTE_TOLERANCE = 1e-6
RELATIVE_TOLERANCE = 1e-5
TOLERANCE = f"{ABSOLUTE_TOLERANCE:g} + {RELATIVE_TOLERANCE:g} × |expected|"
"""How far an obtained number may be from the expected one, in every exercise (float32 answers pass)."""
ORDINALS = ("first", "second", "third", "fourth")


# --------------------------------------------------------------------------- showing values compactly
def show(value, indent: int = 0) -> str:
    """A value in a few lines: small arrays in full, bool masks as '#'/'.' pictures, large arrays summarised; a
    value that cannot be shown (its repr raises) is named by its type."""
    try:
        return _show(value, indent)
    except Exception as error:
        return f"a {type(value).__name__} that cannot be shown ({short_error(error, 120)})"


def _from_torch(value):
    """A torch tensor as a NumPy array; anything else as it is (a tensor can only come from code that imported
    torch, so torch is never imported here)."""
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return value


def _show(value, indent: int) -> str:
    pad = "\n" + " " * indent
    value = _from_torch(value)
    if isinstance(value, np.ndarray):
        if value.dtype == bool and value.ndim == 2 and 0 < max(value.shape) <= 24:
            return f"bool {value.shape} ('#' True):" + "".join(
                pad + "".join("#" if v else "." for v in row) for row in value)
        if value.size <= 40:
            text = np.array2string(value, precision=4, max_line_width=100 - indent, separator=" ")
            return text.replace("\n", pad)
        finite = value[np.isfinite(value)] if value.dtype.kind == "f" else value.ravel()
        span = f", finite values in [{finite.min():.4g}, {finite.max():.4g}]" if finite.size else ""
        kind = "" if value.dtype.kind in "iuf" else f"{value.dtype} "   # the precision of numbers is no error
        return f"{kind}array of shape {value.shape}{span}"
    if isinstance(value, Box):
        return (f"Box(x={value.x:.4f}, y={value.y:.4f}, yaw={value.yaw:.3f}, half_length={value.half_length:.4f}, "
                f"half_width={value.half_width:.4f})")
    if isinstance(value, (list, tuple)):
        shown = [show(v, indent + 2) for v in value[:6]]
        more = f", ... ({len(value)} in all)" if len(value) > 6 else ""
        brackets = "[]" if isinstance(value, list) else "()"
        if sum(map(len, shown)) < 80 and all("\n" not in s for s in shown):
            return brackets[0] + ", ".join(shown) + more + brackets[1]
        return brackets[0] + ("," + pad + " ").join(shown) + more + brackets[1]
    if isinstance(value, (float, np.floating)):
        text = f"{float(value):.10g}"
        return text + ".0" if text.lstrip("-").isdigit() else text     # 87.0, a float, never looks like the int 87
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        text = str(int(value)) if abs(value) < 10 ** 30 else f"an int of {len(str(abs(int(value))))} digits"
        return text
    text = repr(value)
    return text if len(text) <= 200 else text[:200] + " ..."


def two_numbers(expected: float, obtained: float) -> tuple[str, str]:
    """Both numbers with the fewest significant digits (at least 6) that tell them apart: never two equal texts."""
    for digits in range(6, 18):
        expected_text, obtained_text = f"{expected:.{digits}g}", f"{obtained:.{digits}g}"
        if expected_text != obtained_text:
            break
    return expected_text, obtained_text


# --------------------------------------------------------------------------- the inputs stay as they were
def same(before, after) -> bool:
    """True when an argument is unchanged by the learner's call (arrays equal, NaN included; lists item by item)."""
    if isinstance(before, np.ndarray):
        return isinstance(after, np.ndarray) and before.shape == after.shape and before.dtype == after.dtype and (
            np.array_equal(before, after, equal_nan=before.dtype.kind in "fc"))
    if isinstance(before, (list, tuple)):
        return (type(before) is type(after) and len(before) == len(after)
                and all(same(b, a) for b, a in zip(before, after, strict=True)))
    if isinstance(before, float) and math.isnan(before):
        return isinstance(after, float) and math.isnan(after)
    return type(before) is type(after) and bool(before == after)


def shares_memory(obtained, argument) -> bool:
    """True when an array of ``obtained`` (or of a list of arrays) is, or views, an array of ``argument``."""
    got = obtained if isinstance(obtained, (list, tuple)) else [obtained]
    given = argument if isinstance(argument, (list, tuple)) else [argument]
    return any(isinstance(g, np.ndarray) and isinstance(a, np.ndarray) and np.shares_memory(g, a)
               for g in got for a in given)


# --------------------------------------------------------------------------- reading numbers
def read_array(obtained):
    """(obtained as a float array, None) or (None, why it cannot be read as numbers): any array-like is read -- a
    NumPy array of any precision, a list, a tuple, a torch tensor, a number."""
    try:
        return np.asarray(_from_torch(obtained), dtype=float), None
    except Exception as error:                # OverflowError for 10**400, a list of strings, an odd object
        return None, (f"could not compare: expected numbers, obtained a value of type {type(obtained).__name__} "
                      f"({short_error(error, 120)})")


def within_tolerance(obtained: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """Where obtained is within TOLERANCE of expected (NaN == NaN and inf == inf count as agreeing)."""
    return np.isclose(obtained, expected, atol=ABSOLUTE_TOLERANCE, rtol=RELATIVE_TOLERANCE, equal_nan=True)


def _shape_text(shape: tuple) -> str:
    return "one number" if shape == () else f"{shape[0]} numbers" if len(shape) == 1 else f"shape {shape}"


def compare_numbers(expected, obtained) -> str | None:
    """None when obtained is an array-like of expected's shape (a number: shape (), a pair: (2,)) whose values are
    within TOLERANCE of expected's."""
    got, problem = read_array(obtained)
    if problem:
        return problem
    expected = np.asarray(expected, dtype=float)
    if got.shape != expected.shape:
        return f"expected {_shape_text(expected.shape)}, obtained {_shape_text(got.shape)}"
    close = within_tolerance(got, expected)
    if close.all():
        return None
    wrong = np.argwhere(~close)
    first = tuple(int(i) for i in wrong[0])
    expected_text, obtained_text = two_numbers(float(expected[first]), float(got[first]))
    if expected.ndim == 0:
        return f"obtained {obtained_text}, expected {expected_text}: further apart than {TOLERANCE}"
    if expected.ndim == 1 and expected.size <= len(ORDINALS):
        return f"the {ORDINALS[first[0]]} number is {obtained_text}, expected {expected_text}"
    return (f"{len(wrong)} of {expected.size} values differ; the first at {first}: expected {expected_text}, "
            f"obtained {obtained_text}")


def compare_lists_of_arrays(expected, obtained) -> str | None:
    """None when obtained holds one array-like per expected array (in a list, a tuple, ...), each as
    compare_numbers accepts it."""
    try:
        obtained = list(obtained)
    except Exception as error:
        return f"expected a list of {len(expected)} arrays, obtained a {type(obtained).__name__} ({short_error(error)})"
    if len(obtained) != len(expected):
        return f"{len(obtained)} arrays, expected {len(expected)}"
    for i, (e, g) in enumerate(zip(expected, obtained, strict=True)):
        problem = compare_numbers(e, g)
        if problem:
            return f"parameter {i}: {problem}"
    return None


def read_angle(obtained) -> float | None:
    """The obtained value as one float (radians), or None when it is not one number."""
    got, problem = read_array(obtained)
    return None if problem or got.shape != () else float(got)


def angle_between(a: float, b: float) -> float:
    """The angle (rad, in [0, pi]) between two directions."""
    return abs(math.remainder(a - b, 2 * math.pi))


def same_direction(a: float, b: float) -> bool:
    """Whether two angles (rad) are one direction, modulo 2 pi, within TOLERANCE of b."""
    return angle_between(a, b) <= ABSOLUTE_TOLERANCE + RELATIVE_TOLERANCE * abs(b)


def compare_angles(expected, obtained) -> str | None:
    """None when the two angles (rad) are the same direction (equal modulo 2 pi) within TOLERANCE."""
    got = read_angle(obtained)
    if got is None:
        return f"expected an angle (one number, in radians), obtained {show(obtained)}"
    if same_direction(got, expected):
        return None
    difference = angle_between(got, expected)
    return f"the two directions differ by {difference:.3g} rad ({math.degrees(difference):.3g} degrees)"


# --------------------------------------------------------------------------- exact values: indices, bools, None
def _plain(value):
    """NumPy scalars and arrays, tensors, lists and tuples as plain Python values (tuples), to compare exactly."""
    value = _from_torch(value)
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (tuple, list)):
        return tuple(_plain(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _wrong_kind(expected, got) -> str | None:
    """Why ``got`` is not of the kind of ``expected`` (a bool a bool, an int an int, a tuple as long), or None."""
    if isinstance(expected, bool):
        return None if isinstance(got, bool) else (
            f"expected True or False (a bool), obtained {show(got)} (of type {type(got).__name__})")
    if isinstance(expected, int):
        return None if isinstance(got, int) and not isinstance(got, bool) else (
            f"expected an int (an index), obtained {show(got)} (of type {type(got).__name__})")
    if isinstance(expected, tuple):
        if not isinstance(got, tuple) or len(got) != len(expected):
            return f"expected {len(expected)} values, obtained {show(got)}"
        for e, g in zip(expected, got, strict=True):
            problem = _wrong_kind(e, g)
            if problem:
                return problem
    return None


def compare_exact(expected, obtained) -> str | None:
    """None when obtained equals expected as plain values of the same kinds (ints, bools, tuples, None); a tuple may
    come as any array-like (a list, an array)."""
    got, expected = _plain(obtained), _plain(expected)
    if expected is None:
        return None if got is None else f"expected None, obtained {show(got)}"
    problem = _wrong_kind(expected, got)
    if problem:
        return problem
    if bool(got == expected):
        return None
    return f"{show(got)} is not {show(expected)}"


# --------------------------------------------------------------------------- unit slips
def is_real(expected) -> bool:
    """Whether an expected answer is real numbers (a float, a float array, a tuple of floats): not an index, a
    bool, None or a list of arrays. Only such answers can be in the wrong unit."""
    if isinstance(expected, tuple):
        return bool(expected) and all(isinstance(v, (float, np.floating)) for v in expected)
    return isinstance(expected, (float, np.floating)) or (isinstance(expected, np.ndarray)
                                                         and expected.dtype.kind == "f")


def scaled_by(expected, obtained, factor: float, at_most: float = math.inf) -> bool:
    """Whether every obtained value that differs from the expected one is factor times it (within TOLERANCE),
    expected values of size at most ``at_most`` only, and at least one of them not 0 (0 is 0 in every unit)."""
    got, problem = read_array(obtained)
    expected = np.asarray(expected, dtype=float)
    if problem or got.shape != expected.shape:
        return False
    differ = ~within_tolerance(got, expected)
    wrong, right = got[differ], expected[differ]
    return (wrong.size > 0 and bool(np.all(np.abs(right) <= at_most))
            and bool(np.any(np.abs(right) > ABSOLUTE_TOLERANCE))
            and bool(within_tolerance(wrong, factor * right).all()))
