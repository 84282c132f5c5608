"""Notebook 11, beyond the paper: McNemar's exact test of two policies on the same scenes (``singlib.stats``; no
torch)."""

from __future__ import annotations

import numpy as np

from .. import stats
from .compare import pairs
from .framework import Exercise


def _mcnemar_reference(singulated_a, singulated_b):
    """(rate_a - rate_b, stats.mcnemar_test of the discordant scenes): what experiments/shift_study.py reports."""
    a, b = np.asarray(singulated_a, bool), np.asarray(singulated_b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(b & ~a))
    return ((only_a - only_b) / len(a), stats.mcnemar_test(only_a, only_b))


def _outcomes(only_a: int, only_b: int, both: int, neither: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Two outcome arrays with the given counts of scenes, in a shuffled order."""
    a = np.array([True] * only_a + [False] * only_b + [True] * both + [False] * neither)
    b = np.array([False] * only_a + [True] * only_b + [True] * both + [False] * neither)
    order = rng.permutation(len(a))
    return a[order], b[order]


def _mcnemar_cases():
    rng = np.random.default_rng(16)
    counts = [(0, 0, 10, 0), (0, 0, 0, 5), (6, 0, 0, 0), (0, 6, 0, 0), (1, 0, 0, 0), (18, 2, 180, 0),
              (54, 28, 103, 15), (2, 11, 180, 7), (5, 5, 90, 100), (3, 1, 0, 0)]
    cases = [_outcomes(*c, rng) for c in counts]
    cases.append(([True, False, True, True], [True, True, False, False]))          # plain lists work too
    for _ in range(29):
        n = int(rng.integers(1, 301))
        a = rng.random(n) < rng.uniform(0.3, 1.0)
        b = np.where(rng.random(n) < rng.uniform(0.5, 1.0), a, rng.random(n) < rng.uniform(0.3, 1.0))
        cases.append((a, b))
    return cases


EXERCISES = [
    Exercise(
        "mcnemar_test", "11_beyond_the_paper",
        "(difference a - b of the success rates, two-sided p-value of McNemar's exact test), two floats, from the "
        "outcomes (True: singulated) of two policies on the same scenes; p = 1 when no scene has different outcomes.",
        ("singulated_a", "singulated_b"), _mcnemar_reference, _mcnemar_cases, pairs(1e-9),
        ("the scenes both singulated, or both failed, say nothing about which policy is better: the test looks only "
         "at the scenes where the outcomes differ, and asks whether they split evenly; it is two-sided. The "
         "difference of the rates is over all the scenes.",
         "only_a = sum(a & ~b), only_b = sum(b & ~a); difference (only_a - only_b) / n; p = "
         "scipy.stats.binomtest(only_a, only_a + only_b, 0.5).pvalue, or 1.0 when only_a + only_b == 0.")),
]
