"""The statistics of the evaluation, in one place: intervals, tests and the power of a comparison.

Plain functions of numbers and arrays (no episode records, no files), used by ``evaluation`` (rates and their
intervals, seeds of one policy, one policy against another), ``similarity`` (decision errors) and the notebooks.

* ``wilson_interval`` -- the Wilson score interval of a binomial proportion (Wilson 1927, JASA 22:209-212); it does
  not collapse at 0 % or 100 % as the normal approximation p +- z sqrt(p (1 - p) / n) does;
* ``two_proportion_test`` -- the pooled two-proportion z-test of two success rates (all episodes of a side pooled);
* ``mcnemar_test`` -- McNemar's exact test of two policies played on the same scenes (paired outcomes);
* ``t_interval`` and ``welch_test`` -- over seeds: the Student t interval of a mean of a few per-seed values and
  Welch's unequal-variance t-test of two such sets;
* ``standard_error`` -- of a mean;
* ``detectable_difference`` -- the smallest true difference of two means a test detects with a given power;
* ``bootstrap_difference`` -- a percentile bootstrap interval of a difference of means, resampling whole groups
  (the pushes of one episode) when given them;
* ``p_value_text`` -- a p-value as the tables print it: three decimals, or "< 0.001" where three decimals would
  read 0.000.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import binomtest, mannwhitneyu, norm, t, ttest_1samp, ttest_ind

Z95 = 1.959964
"""The standard normal quantile of a two-sided 95 % interval, z_{0.975}."""


P_VALUE_FLOOR = 0.001
"""Below this a p-value is printed as "< 0.001": three decimals would show 0.000, which reads as impossible."""


def p_value_text(p: float) -> str:
    """A p-value for a table or a sentence: '0.012', '< 0.001', or 'n/a' for a NaN (a test with nothing to test)."""
    if not math.isfinite(p):
        return "n/a"
    return f"< {P_VALUE_FLOOR}" if p < P_VALUE_FLOOR else f"{p:.3f}"


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a binomial proportion; (0, 1) for no trials."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)     # exact ends: rounding can leave 1 - 1e-16
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return (low, high)


def two_proportion_test(rate_a: float, trials_a: int, rate_b: float, trials_b: int) -> float:
    """Two-sided p-value of the pooled two-proportion z-test of rate_a (of trials_a) against rate_b (of trials_b).

    Under the null hypothesis both sides share one rate, estimated from all trials pooled; 1.0 when both always (or
    never) succeed: no evidence of a difference.
    """
    pooled = (rate_a * trials_a + rate_b * trials_b) / (trials_a + trials_b)
    if not 0 < pooled < 1:
        return 1.0
    z = (rate_a - rate_b) / math.sqrt(pooled * (1 - pooled) * (1 / trials_a + 1 / trials_b))
    return float(2 * norm.sf(abs(z)))


def mcnemar_test(only_a: int, only_b: int) -> float:
    """Two-sided p-value of McNemar's exact test of two policies played on the same scenes.

    only_a: the scenes only policy a succeeded on; only_b: those only b did. The scenes both (or neither) succeeded
    on say nothing about which is better; under the null hypothesis each discordant scene is a's or b's with
    probability 1/2, so the test is the exact binomial test of only_a out of only_a + only_b (McNemar 1947,
    Psychometrika 12:153-157). 1.0 when there is no discordant scene: no evidence of a difference.
    """
    if only_a < 0 or only_b < 0 or only_a != int(only_a) or only_b != int(only_b):
        raise ValueError(f"mcnemar_test takes two counts of scenes (whole numbers >= 0), got {only_a!r}, {only_b!r}")
    discordant = int(only_a) + int(only_b)
    if discordant == 0:
        return 1.0
    return float(binomtest(int(only_a), discordant, 0.5).pvalue)


def scene_test(differences) -> float:
    """Two-sided p-value that paired differences average 0: a one-sample t-test over the scenes.

    differences: float (n,), one per scene, e.g. a heuristic's success on the scene minus a learned policy's mean
    success over its seeds on that scene. The scene is the unit that is drawn independently; several seeds on one
    scene are not independent pairs against a heuristic's single outcome there, so pooling them into McNemar's test
    would count that outcome once per seed. 1.0 when every difference is 0; with one seed the differences are -1, 0,
    1 and the test is close to McNemar's normal approximation.
    """
    d = np.asarray(differences, float)
    if d.ndim != 1 or len(d) < 2:
        raise ValueError(f"scene_test needs a 1-d array of at least 2 differences, got shape {d.shape}")
    if np.all(d == d[0]):
        return 1.0 if d[0] == 0 else 0.0
    return float(ttest_1samp(d, 0.0).pvalue)


def t_interval(values, confidence: float = 0.95) -> tuple[float, float]:
    """The Student t interval of the mean of a few values (e.g. one rate per seed); (nan, nan) with fewer than 2."""
    values = np.asarray(values, float)
    if len(values) < 2:
        return (math.nan, math.nan)
    half = t.ppf(1 - (1 - confidence) / 2, len(values) - 1) * values.std(ddof=1) / math.sqrt(len(values))
    return (float(values.mean() - half), float(values.mean() + half))


def welch_test(values_a, values_b) -> float:
    """Two-sided p-value of Welch's t-test (unequal variances) of two sets of values, e.g. per-seed success rates.

    NaN with fewer than 2 values a side or when neither side varies (the test is undefined); with 3 a side it is
    only a rough guide.
    """
    values_a, values_b = np.asarray(values_a, float), np.asarray(values_b, float)
    if len(values_a) < 2 or len(values_b) < 2 or np.ptp(values_a) + np.ptp(values_b) == 0:
        return math.nan
    return float(ttest_ind(values_a, values_b, equal_var=False).pvalue)


def standard_error(values) -> float:
    """The standard error of the mean, std (ddof 1) / sqrt(n); NaN with fewer than 2 values."""
    values = np.asarray(values, float)
    return float(values.std(ddof=1) / math.sqrt(len(values))) if len(values) > 1 else math.nan


def detectable_difference(sd: float, n_per_side: int, alpha: float = 0.05, power: float = 0.8) -> float:
    """The smallest difference of two means that a two-sided test at level alpha detects with this power.

    sd: the standard deviation of one measurement (e.g. one seed's success rate); n_per_side: measurements
    per side. The difference of the two means has standard error sd * sqrt(2 / n); it is detected with
    probability ``power`` when it is (z_{1 - alpha/2} + z_power) standard errors (normal approximation).
    """
    if n_per_side < 1 or sd < 0 or not 0 < alpha < 1 or not 0 < power < 1:
        raise ValueError(f"need sd >= 0, n_per_side >= 1, alpha and power in (0, 1); got {sd}, {n_per_side}, "
                         f"{alpha}, {power}")
    return float((norm.ppf(1 - alpha / 2) + norm.ppf(power)) * sd * math.sqrt(2 / n_per_side))


def bootstrap_difference(a, b, resamples: int = 5000, seed: int = 0, groups_a=None, groups_b=None) -> dict:
    """Mean(a) - mean(b) with a 95 % percentile bootstrap interval.

    groups_a / groups_b: optional group labels (e.g. the episode of each push); the bootstrap then resamples whole
    groups, because the values of one group are not independent. Also returns the two-sided Mann-Whitney U p-value
    (values as if independent). The same seed gives the same interval.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    rng = np.random.default_rng(seed)

    def group_totals(x, groups):
        """Per-group sums and counts: a resample of whole groups has mean sum(sums) / sum(counts)."""
        if groups is None:
            return x, np.ones(len(x))
        _, index = np.unique(np.asarray(groups), return_inverse=True)
        return np.bincount(index, weights=x), np.bincount(index).astype(float)

    def resampled_means(sums, counts):
        picks = rng.integers(0, len(sums), (resamples, len(sums)))
        return sums[picks].sum(1) / counts[picks].sum(1)

    diffs = resampled_means(*group_totals(a, groups_a)) - resampled_means(*group_totals(b, groups_b))
    low, high = np.percentile(diffs, [2.5, 97.5])
    return {"difference": float(a.mean() - b.mean()), "ci": [float(low), float(high)],
            "p_mann_whitney": float(mannwhitneyu(a, b, alternative="two-sided").pvalue), "resamples": resamples}


def paired_success_test(successes_a, successes_b) -> dict:
    """Two policies on the same scenes: success a - success b and the exact McNemar test.

    successes_a, successes_b: bool (n,), the outcome of each policy on scene i (pairs, e.g. the same evaluation scene
    and training seed). Only the discordant pairs carry information: p is ``mcnemar_test(only_a, only_b)``, the exact
    two-sided binomial test of the discordant pairs. Returns difference (fraction), only_a, only_b, p, pairs.
    """
    a, b = np.asarray(successes_a, bool), np.asarray(successes_b, bool)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired outcomes must be two 1-d arrays of one length, got shapes {a.shape} and {b.shape}")
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(b & ~a))
    return {"difference": (only_a - only_b) / len(a) if len(a) else math.nan, "only_a": only_a, "only_b": only_b,
            "p": mcnemar_test(only_a, only_b), "pairs": len(a)}
