"""Notebook 08, the results: the Wilson interval and the two-proportion test (``singlib.stats``; no torch)."""

from __future__ import annotations

import numpy as np

from .. import stats
from .compare import pairs
from .framework import Exercise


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
    return (rate_a - rate_b, stats.two_proportion_test(rate_a, trials_a, rate_b, trials_b))


def _two_proportion_cases():
    cases = [(190, 200, 180, 200), (569, 600, 564, 600), (180, 200, 190, 200), (100, 200, 100, 200),
             (200, 200, 200, 200), (0, 50, 0, 50), (10, 10, 0, 10), (1, 1, 0, 1), (45, 50, 180, 200)]
    rng = np.random.default_rng(13)
    for _ in range(31):
        na, nb = (int(v) for v in rng.integers(1, 601, 2))
        cases.append((int(rng.integers(0, na + 1)), na, int(rng.integers(0, nb + 1)), nb))
    return cases


EXERCISES = [
    Exercise(
        "wilson_interval", "08_results",
        "The Wilson score interval (low, high), two floats, of a success rate: successes out of trials, z the "
        "normal quantile; (0, 1) when there are no trials.",
        ("successes", "trials", "z"), stats.wilson_interval, _wilson_cases, pairs(1e-9),
        ("the Wilson interval is not centred on p = successes / trials, and it stays wider than 0 at 0 % and "
         "100 %; with no trials nothing is known: (0, 1).",
         "centre (p + z^2 / (2 n)) / (1 + z^2 / n), half-width z sqrt(p (1 - p) / n + z^2 / (4 n^2)) / "
         "(1 + z^2 / n); cut to [0, 1].")),
    Exercise(
        "two_proportion_test", "08_results",
        "(difference a - b of the success rates, two-sided p-value of the pooled two-proportion z-test), two "
        "floats; p = 1 when both always or never succeed.",
        ("successes_a", "trials_a", "successes_b", "trials_b"), _two_proportion_reference, _two_proportion_cases,
        pairs(1e-9),
        ("under the null hypothesis both sides share one rate, estimated from all trials together; the p-value "
         "counts both tails; the difference is a minus b.",
         "pooled p = (s_a + s_b) / (n_a + n_b), standard error sqrt(p (1 - p) (1 / n_a + 1 / n_b)), z = (p_a - "
         "p_b) / se; two-sided p = 2 (1 - Phi(|z|)) = 2 * scipy.stats.norm.sf(abs(z)).")),
]
