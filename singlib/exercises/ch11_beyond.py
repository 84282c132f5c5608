"""Notebook 11, beyond the paper: McNemar's exact test of two policies on the same scenes, and the two units of
evidence of a method comparison, (scene, seed) pairs against training seeds (``singlib.stats``; no torch)."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import binomtest, chi2, norm, ttest_ind

from .. import stats
from .compare import compare_numbers
from .framework import Exercise, bind
from .mistakes import Mistake

# singlib's functions these graders compare with, bound when singlib.exercises is imported
MCNEMAR_TEST = bind(stats, "mcnemar_test")
PAIRED_SUCCESS_TEST = bind(stats, "paired_success_test")
WELCH_TEST = bind(stats, "welch_test")


def _mcnemar_reference(singulated_a, singulated_b):
    """(rate_a - rate_b, stats.mcnemar_test of the discordant scenes): what experiments/shift_study.py reports."""
    a, b = np.asarray(singulated_a, bool), np.asarray(singulated_b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(b & ~a))
    return ((only_a - only_b) / len(a), MCNEMAR_TEST(only_a, only_b))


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
    pooled = PAIRED_SUCCESS_TEST(a.ravel(), b.ravel())["p"]
    return (pooled, WELCH_TEST(a.mean(axis=1), b.mean(axis=1)))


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


# --------------------------------------------------------------------------- the mistakes they recognise
def _discordant(singulated_a, singulated_b) -> tuple[int, int, int]:
    """(scenes only a singulated, scenes only b singulated, scenes)."""
    a, b = np.asarray(singulated_a, bool), np.asarray(singulated_b, bool)
    return int(np.sum(a & ~b)), int(np.sum(b & ~a)), a.size


def _unpaired_test(singulated_a, singulated_b):
    """The pooled two-proportion z-test of the two rates, as if the scenes were different ones."""
    rate_a, rate_b = float(np.mean(singulated_a)), float(np.mean(singulated_b))
    pooled = (rate_a + rate_b) / 2
    if pooled in (0, 1):
        return rate_a - rate_b, 1.0
    error = math.sqrt(pooled * (1 - pooled) * 2 / len(singulated_a))
    return rate_a - rate_b, 2 * norm.sf(abs(rate_a - rate_b) / error)


def _one_sided(args, expected, obtained):
    only_a, only_b, _ = _discordant(*args)
    return only_a + only_b > 0 and any(
        compare_numbers((expected[0], binomtest(only_a, only_a + only_b, 0.5, alternative=side).pvalue),
                        obtained) is None for side in ("greater", "less"))


def _binomial_over_every_scene(singulated_a, singulated_b):
    only_a, only_b, n = _discordant(singulated_a, singulated_b)
    return (only_a - only_b) / n, binomtest(only_a, n, 0.5).pvalue


def _chi_square(singulated_a, singulated_b):
    only_a, only_b, n = _discordant(singulated_a, singulated_b)
    if only_a + only_b == 0:
        return 0.0, 1.0
    return (only_a - only_b) / n, chi2.sf((abs(only_a - only_b) - 1) ** 2 / (only_a + only_b), 1)


def _b_minus_a(args, expected, obtained):
    return expected[0] != 0 and compare_numbers((-expected[0], expected[1]), obtained) is None


def _both_from_the_pairs(args, expected, obtained):
    return compare_numbers((expected[0], expected[0]), obtained) is None


def _seed_rates(successes_a, successes_b):
    return np.asarray(successes_a, bool).mean(axis=1), np.asarray(successes_b, bool).mean(axis=1)


def _student(successes_a, successes_b):
    pooled = PAIRED_SUCCESS_TEST(np.ravel(successes_a), np.ravel(successes_b))["p"]
    return pooled, ttest_ind(*_seed_rates(successes_a, successes_b)).pvalue


def _first_seed_only(successes_a, successes_b):
    first = PAIRED_SUCCESS_TEST(np.asarray(successes_a)[0], np.asarray(successes_b)[0])["p"]
    return first, ttest_ind(*_seed_rates(successes_a, successes_b), equal_var=False).pvalue


def _welch_over_every_pair(successes_a, successes_b):
    a, b = np.ravel(np.asarray(successes_a, bool)), np.ravel(np.asarray(successes_b, bool))
    return PAIRED_SUCCESS_TEST(a, b)["p"], ttest_ind(a, b, equal_var=False).pvalue


EXERCISES = [
    Exercise(
        "mcnemar_test", "11_beyond_the_paper",
        "(difference a - b of the success rates, two-sided p-value of McNemar's exact test), two numbers (a tuple, "
        "or any array-like of two), from the outcomes (True: singulated) of two policies on the same scenes; p = 1 "
        "when no scene has different outcomes.",
        ("singulated_a", "singulated_b"), _mcnemar_reference, _mcnemar_cases, compare_numbers,
        ("the scenes both singulated, or both failed, say nothing about which policy is better: the test looks only "
         "at the scenes where the outcomes differ, and asks whether they split evenly; it is two-sided. The "
         "difference of the rates is over all the scenes.",
         "count only_a, the scenes a singulated and b did not, and only_b the other way round; under the null "
         "hypothesis each of those only_a + only_b scenes is a fair coin between a and b.",
         "only_a = sum(a & ~b), only_b = sum(b & ~a); difference (only_a - only_b) / n; p = "
         "scipy.stats.binomtest(only_a, only_a + only_b, 0.5).pvalue, or 1.0 when only_a + only_b == 0."),
        library=(MCNEMAR_TEST,),
        mistakes=(
            Mistake("the difference the wrong way round: it is a - b",
                    "difference = (only_a - only_b) / n.",
                    looks_like=_b_minus_a),
            Mistake("a one-sided p-value: the test is two-sided",
                    "binomtest's default alternative, 'two-sided', is the one: do not pass alternative=.",
                    looks_like=_one_sided),
            Mistake("a binomial test over all n scenes: only the scenes where the outcomes differ count",
                    "the number of trials of the binomial test is only_a + only_b, not the number of scenes.",
                    answer=_binomial_over_every_scene),
            Mistake("the large-sample chi-square approximation: the statement asks for the exact test",
                    "the exact test is binomial: scipy.stats.binomtest(only_a, only_a + only_b, 0.5).",
                    answer=_chi_square),
            Mistake("a test of the two rates as if the scenes were different: the scenes are the same, so the test "
                    "is paired",
                    "both policies played the same scenes: compare them scene by scene, only where their outcomes "
                    "differ.",
                    answer=_unpaired_test))),
    Exercise(
        "method_tests", "11_beyond_the_paper",
        "(p_scene_pairs, p_seeds), two numbers (a tuple, or any array-like of two), from two methods' outcomes as "
        "(seeds, scenes) arrays (True: singulated; seed k of each on the same scenes): McNemar's exact two-sided "
        "test over every (scene, seed) pair pooled, and Welch's two-sided t-test on the per-seed success rates.",
        ("successes_a", "successes_b"), _method_tests_reference, _method_cases, compare_numbers,
        ("two tests of the same records. The first flattens both arrays into one long list of pairs (scene i of "
         "seed k of a beside scene i of seed k of b) and runs McNemar's test on it. The second first turns each "
         "row (a seed) into one number, its success rate, and compares the two sets of rates.",
         "Welch's test does not assume the two methods' seed-to-seed spreads are equal (equal_var=False). The "
         "exercise above (mcnemar_test) is the first test.",
         "p_scene_pairs = the second value of mcnemar_test(a.ravel(), b.ravel()); p_seeds = "
         "scipy.stats.ttest_ind(a.mean(axis=1), b.mean(axis=1), equal_var=False).pvalue, with a, b = "
         "np.asarray(..., bool)."),
        library=(PAIRED_SUCCESS_TEST, WELCH_TEST),
        mistakes=(
            Mistake("both values from the pooled (scene, seed) pairs: the second test is over the seeds, one success "
                    "rate per seed",
                    "p_seeds compares the rows' means, a.mean(axis=1) against b.mean(axis=1): one number per seed.",
                    looks_like=_both_from_the_pairs),
            Mistake("Student's t-test (equal spreads assumed): Welch's does not assume them",
                    "pass equal_var=False to scipy.stats.ttest_ind.",
                    answer=_student),
            Mistake("McNemar's test on the first seed's scenes only: the first test pools every (scene, seed) pair",
                    "flatten both arrays (a.ravel(), b.ravel()) before counting the discordant pairs.",
                    answer=_first_seed_only),
            Mistake("Welch's test over every (scene, seed) outcome: the seeds are the unit of the second test",
                    "first turn each seed's row into its success rate (a.mean(axis=1)), then test those rates.",
                    answer=_welch_over_every_pair))),
]
