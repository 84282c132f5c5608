"""Notebook 11, beyond the paper: McNemar's exact test of two policies on the same scenes, and the two units of
evidence of a method comparison, (scene, seed) pairs against training seeds (``singlib.stats``; no torch)."""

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


def _method_tests_reference(successes_a, successes_b):
    """(McNemar p over every (scene, seed) pair pooled, Welch p over the per-seed rates): what results/beyond's
    ``scene_pairs`` and ``p_seeds`` hold for a new method against a paper agent."""
    a, b = np.asarray(successes_a, bool), np.asarray(successes_b, bool)
    pooled = stats.paired_success_test(a.ravel(), b.ravel())["p"]
    return (pooled, stats.welch_test(a.mean(axis=1), b.mean(axis=1)))


def _method_cases():
    """Outcome matrices (seeds, scenes) of two methods, seed k of each on the same scenes; at least 2 seeds a side
    and rates that vary from seed to seed (Welch's test is then defined)."""
    rng = np.random.default_rng(35)
    cases = [(np.array([[True, True, False, True], [True, False, False, True]]),
              np.array([[True, False, False, False], [False, True, False, True]])),
             ([[True, True, True], [True, True, False], [False, True, True]],           # plain lists work too
              [[True, False, True], [False, False, True], [True, True, True]])]
    while len(cases) < 24:
        seeds, scenes = int(rng.integers(2, 6)), int(rng.integers(20, 201))
        rate_a = np.clip(rng.normal(rng.uniform(0.8, 0.97), 0.04, seeds), 0, 1)
        rate_b = np.clip(rng.normal(rng.uniform(0.8, 0.97), 0.04, seeds), 0, 1)
        a = rng.random((seeds, scenes)) < rate_a[:, None]
        b = rng.random((seeds, scenes)) < rate_b[:, None]
        if np.ptp(a.mean(1)) + np.ptp(b.mean(1)) > 0:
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
    Exercise(
        "method_tests", "11_beyond_the_paper",
        "(p_scene_pairs, p_seeds), two floats, from two methods' outcomes as (seeds, scenes) arrays (True: singulated; "
        "seed k of each on the same scenes): McNemar's exact two-sided test over every (scene, seed) pair pooled, and "
        "Welch's two-sided t-test on the per-seed success rates.",
        ("successes_a", "successes_b"), _method_tests_reference, _method_cases, pairs(1e-9),
        ("two tests of the same records. The first flattens both arrays into one long list of pairs (scene i of "
         "seed k of a beside scene i of seed k of b) and runs McNemar's test on it. The second first turns each "
         "row (a seed) into one number, its success rate, and compares the two sets of rates.",
         "Welch's test does not assume the two methods' seed-to-seed spreads are equal (equal_var=False). The "
         "exercise above (mcnemar_test) is the first test.",
         "p_scene_pairs = the second value of mcnemar_test(a.ravel(), b.ravel()); p_seeds = "
         "scipy.stats.ttest_ind(a.mean(axis=1), b.mean(axis=1), equal_var=False).pvalue, with a, b = "
         "np.asarray(..., bool).")),
]
