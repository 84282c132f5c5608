"""Notebook 10, why shaping did not help: how big a difference n seeds a side can detect (no torch)."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

from .. import stats
from .compare import compare_numbers
from .framework import Exercise, bind
from .mistakes import Mistake

# singlib's function this grader compares with, bound when singlib.exercises is imported
DETECTABLE_DIFFERENCE = bind(stats, "detectable_difference")


def _detectable_cases():
    cases = [(0.018, 3, 0.05, 0.8), (0.018, 1, 0.05, 0.8), (0.03, 10, 0.05, 0.8), (0.0, 3, 0.05, 0.8),
             (0.018, 3, 0.01, 0.8), (0.018, 3, 0.05, 0.9)]
    rng = np.random.default_rng(15)
    for _ in range(24):
        cases.append((float(rng.uniform(0.001, 0.05)), int(rng.integers(1, 21)), float(rng.choice([0.05, 0.01, 0.1])),
                      float(rng.choice([0.8, 0.9, 0.5]))))
    return cases


EXERCISES = [
    Exercise(
        "detectable_difference", "10_why_shaping_did_not_help",
        "The smallest difference of two means of n_per_side measurements each (standard deviation sd) that a "
        "two-sided test at level alpha detects with the given power (normal approximation), one number.",
        ("sd", "n_per_side", "alpha", "power"), DETECTABLE_DIFFERENCE, _detectable_cases, compare_numbers,
        ("it is a difference of two means, each of n values, so its standard error is larger than one mean's; "
         "the test is two-sided, and the power adds a second quantile.",
         "one mean of n values has standard error sd / sqrt(n); the difference of two independent ones has the "
         "two variances added; the detectable difference is a number of those standard errors.",
         "standard error sd sqrt(2 / n); the difference is (z_{1 - alpha/2} + z_power) standard errors: "
         "(norm.ppf(1 - alpha / 2) + norm.ppf(power)) * sd * sqrt(2 / n)."),
        mistakes=(
            Mistake("sqrt(2) too small: the standard error of one mean, sd / sqrt(n), not of a difference of two",
                    "a difference of two means of n values each has standard error sd * sqrt(2 / n).",
                    looks_like=lambda args, expected, obtained: compare_numbers(expected / math.sqrt(2),
                                                                                obtained) is None),
            Mistake("a one-sided quantile: the test is two-sided, z_{1 - alpha/2}",
                    "norm.ppf(1 - alpha / 2), not norm.ppf(1 - alpha).",
                    answer=lambda sd, n, alpha, power: (norm.ppf(1 - alpha) + norm.ppf(power)) * sd * math.sqrt(
                        2 / n)),
            Mistake("only the significance quantile (50 % power): the power adds z_power",
                    "(norm.ppf(1 - alpha / 2) + norm.ppf(power)) standard errors: two quantiles.",
                    answer=lambda sd, n, alpha, power: norm.ppf(1 - alpha / 2) * sd * math.sqrt(2 / n)))),
]
