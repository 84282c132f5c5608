"""The mistakes a grader recognises, so that what it says and the first hint it gives follow the mistake made.

A ``Mistake`` is either a known wrong formula (``answer``: the arguments -> the value that formula gives; the
obtained value is that mistake when the exercise's own comparison accepts it as that value) or a test of the
obtained value (``looks_like``). Every exercise lists its own; the unit slips (``UNIT_SLIPS``) are tried first in
every exercise whose answer is real numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .compare import is_real, scaled_by


@dataclass(frozen=True)
class Mistake:
    """A known wrong answer: what the learner is told about it and the first hint step it calls for.

    why: what is wrong, one line (the grader's "why:" line).
    hint: the first hint step for this mistake (the exercise's other steps follow it).
    answer: the value a wrong formula gives, from the case's arguments; or
    looks_like: (arguments, expected, obtained) -> True when obtained is this mistake.
    """

    why: str
    hint: str
    answer: Callable[..., Any] | None = None
    looks_like: Callable[[tuple, Any, Any], bool] | None = None

    def __post_init__(self):
        if (self.answer is None) == (self.looks_like is None):
            raise TypeError("a Mistake has either an answer (a wrong formula) or a looks_like test")


DEGREES = Mistake(
    "each wrong value is 180/π (57.3) times the expected one: degrees where the statement asks for radians?",
    "work in radians throughout: math.atan2, math.cos and np.cos take and give radians; no math.degrees or "
    "np.rad2deg anywhere.",
    looks_like=lambda args, expected, obtained: is_real(expected) and scaled_by(expected, obtained, 180 / math.pi))
PERCENT = Mistake(
    "each wrong value is 100 times the expected one: a percent where the statement asks for a fraction (0.9, "
    "not 90)?",
    "rates, probabilities and p-values are fractions between 0 and 1 here: leave out the * 100.",
    looks_like=lambda args, expected, obtained: is_real(expected) and scaled_by(expected, obtained, 100, at_most=1))
UNIT_SLIPS = (DEGREES, PERCENT)
"""Tried in every exercise before its own mistakes (they apply only where the answer is real numbers)."""
