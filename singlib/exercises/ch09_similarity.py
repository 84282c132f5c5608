"""Notebook 09, decision similarity: the paper's error between two push directions (no torch)."""

from __future__ import annotations

import math

import numpy as np

from .. import rewards
from .compare import compare_numbers
from .framework import Exercise, bind
from .mistakes import Mistake

# singlib's function this grader compares with, bound when singlib.exercises is imported
ANGLE_ERROR = bind(rewards, "angle_error")


def _decision_error_reference(theta_p, theta_h):
    return float(ANGLE_ERROR(theta_p, theta_h))


def _decision_error_cases():
    cases = [(0.4, 0.4), (0.0, math.pi), (math.pi / 2, 0.0), (math.pi - 0.1, -math.pi + 0.1), (-3.0, 3.0),
             (0.2, 0.2 + 2 * math.pi), (5 * math.pi, 0.0)]
    rng = np.random.default_rng(14)
    cases += [tuple(float(v) for v in rng.uniform(-math.pi, math.pi, 2)) for _ in range(33)]
    return cases


EXERCISES = [
    Exercise(
        "decision_error", "09_similarity",
        "The paper's error between two push directions, one number: e(theta_p, theta_h) = (1 - cos|theta_h - "
        "theta_p|) / 2, in [0, 1].",
        ("theta_p", "theta_h"), _decision_error_reference, _decision_error_cases, compare_numbers,
        ("0 for the same direction, 1/2 at right angles, 1 for opposite ones; angles 2 pi apart are the same "
         "direction.",
         "the cosine of the difference of the two angles is 1 for the same direction and -1 for opposite ones; "
         "it is 2 pi-periodic, so it takes care of the wrap-around by itself.",
         "(1 - math.cos(theta_h - theta_p)) / 2: the cosine takes care of the wrap-around."),
        library=(ANGLE_ERROR,),
        mistakes=(
            Mistake("the difference of the angles divided by pi: the paper's error is (1 - cos|theta_h - theta_p|) "
                    "/ 2, which wraps around",
                    "use the cosine of the difference rather than the difference itself: angles 2 pi apart are one "
                    "direction.",
                    answer=lambda theta_p, theta_h: abs(theta_h - theta_p) / math.pi),
            Mistake("1 - e: the same direction must give 0 and opposite ones 1",
                    "(1 - cos(...)) / 2, not (1 + cos(...)) / 2.",
                    answer=lambda theta_p, theta_h: (1 + math.cos(theta_h - theta_p)) / 2))),
]
