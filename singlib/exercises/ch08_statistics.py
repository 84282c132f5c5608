"""Notebook 08, the results: the Wilson interval and the two-proportion test (``singlib.stats``; no torch)."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

from .. import stats
from .compare import compare_numbers
from .framework import Exercise, bind
from .mistakes import Mistake

# singlib's functions these graders compare with, bound when singlib.exercises is imported
WILSON_INTERVAL = bind(stats, "wilson_interval")
TWO_PROPORTION_TEST = bind(stats, "two_proportion_test")


def _wilson_cases():
    z95 = stats.Z95
    cases = [(10, 10, z95), (0, 0, z95), (0, 10, z95), (1, 1, z95), (197, 200, z95), (95, 100, z95),
             (50, 100, z95), (3, 7, 1.0), (596, 600, 2.575829)]
    rng = np.random.default_rng(12)
    for _ in range(31):
        trials = int(rng.integers(1, 601))
        cases.append((int(rng.integers(0, trials + 1)), trials, float(rng.choice([z95, 1.0, 2.575829]))))
    return cases


def _two_proportion_reference(successes_a, trials_a, successes_b, trials_b):
    """(difference a - b, stats.two_proportion_test): the pooled two-proportion test of two fixed agents."""
    rate_a, rate_b = successes_a / trials_a, successes_b / trials_b
    return (rate_a - rate_b, TWO_PROPORTION_TEST(rate_a, trials_a, rate_b, trials_b))


def _two_proportion_cases():
    cases = [(190, 200, 180, 200), (569, 600, 564, 600), (180, 200, 190, 200), (100, 200, 100, 200),
             (200, 200, 200, 200), (0, 50, 0, 50), (10, 10, 0, 10), (1, 1, 0, 1), (45, 50, 180, 200)]
    rng = np.random.default_rng(13)
    for _ in range(31):
        na, nb = (int(v) for v in rng.integers(1, 601, 2))
        cases.append((int(rng.integers(0, na + 1)), na, int(rng.integers(0, nb + 1)), nb))
    return cases


# --------------------------------------------------------------------------- the mistakes they recognise
def _wald_interval(successes, trials, z):
    """The textbook interval p +- z sqrt(p (1 - p) / n), cut to [0, 1]."""
    p = successes / trials
    half = z * math.sqrt(p * (1 - p) / trials)
    return max(0.0, p - half), min(1.0, p + half)


def _unpooled_test(successes_a, trials_a, successes_b, trials_b):
    """The standard error of each side's own rate: no common rate under the null hypothesis."""
    rate_a, rate_b = successes_a / trials_a, successes_b / trials_b
    error = math.sqrt(rate_a * (1 - rate_a) / trials_a + rate_b * (1 - rate_b) / trials_b)
    return rate_a - rate_b, 2 * norm.sf(abs(rate_a - rate_b) / error)


def _half_the_p_value(args, expected, obtained):
    """The right difference and half the two-sided p-value: one tail."""
    return expected[1] < 1 and compare_numbers((expected[0], expected[1] / 2), obtained) is None


def _b_minus_a(args, expected, obtained):
    return expected[0] != 0 and compare_numbers((-expected[0], expected[1]), obtained) is None


EXERCISES = [
    Exercise(
        "wilson_interval", "08_results",
        "The Wilson score interval (low, high), two numbers (a tuple, or any array-like of two), of a success "
        "rate: successes out of trials, z the normal quantile; (0, 1) when there are no trials.",
        ("successes", "trials", "z"), WILSON_INTERVAL, _wilson_cases, compare_numbers,
        ("the Wilson interval is not centred on p = successes / trials, and it stays wider than 0 at 0 % and "
         "100 %; with no trials nothing is known: (0, 1).",
         "both the centre and the half-width are divided by 1 + z^2 / n; the centre is p pulled toward 1/2 by "
         "z^2 / (2 n), and the half-width has a z^2 / (4 n^2) term beside p (1 - p) / n.",
         "centre (p + z^2 / (2 n)) / (1 + z^2 / n), half-width z sqrt(p (1 - p) / n + z^2 / (4 n^2)) / "
         "(1 + z^2 / n); cut to [0, 1]."),
        mistakes=(
            Mistake("the textbook (Wald) interval p +- z sqrt(p (1 - p) / n): the Wilson interval is not centred on p",
                    "the Wald interval has width 0 at 0 % and 100 %; Wilson's centre is (p + z^2 / (2 n)) / "
                    "(1 + z^2 / n), not p.",
                    answer=_wald_interval),)),
    Exercise(
        "two_proportion_test", "08_results",
        "(difference a - b of the success rates, two-sided p-value of the pooled two-proportion z-test), two "
        "numbers (a tuple, or any array-like of two); p = 1 when both always or never succeed.",
        ("successes_a", "trials_a", "successes_b", "trials_b"), _two_proportion_reference, _two_proportion_cases,
        compare_numbers,
        ("under the null hypothesis both sides share one rate, estimated from all trials together; the p-value "
         "counts both tails; the difference is a minus b.",
         "z is the difference of the rates over its standard error, computed from the pooled rate and both sample "
         "sizes; the two-sided p-value is the chance of a |z| at least that large; p = 1 when the pooled rate is "
         "0 or 1.",
         "pooled p = (s_a + s_b) / (n_a + n_b), standard error sqrt(p (1 - p) (1 / n_a + 1 / n_b)), z = (p_a - "
         "p_b) / se; two-sided p = 2 (1 - Phi(|z|)) = 2 * scipy.stats.norm.sf(abs(z))."),
        library=(TWO_PROPORTION_TEST,),
        mistakes=(
            Mistake("the unpooled standard error: under the null hypothesis both sides share one rate",
                    "estimate the one common rate from all trials together, (s_a + s_b) / (n_a + n_b), and use it "
                    "in the standard error.",
                    answer=_unpooled_test),
            Mistake("half the two-sided p-value: a one-sided test",
                    "the test is two-sided: count both tails, 2 * norm.sf(abs(z)).",
                    looks_like=_half_the_p_value),
            Mistake("the difference the wrong way round: it is a - b",
                    "difference = successes_a / trials_a - successes_b / trials_b.",
                    looks_like=_b_minus_a))),
]
