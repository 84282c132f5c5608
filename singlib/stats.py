"""The statistics of the evaluation, in one place: intervals, tests and the power of a comparison.

Plain functions of numbers and arrays (no episode records, no files), used by ``evaluation`` (rates and their
intervals, seeds of one policy, one policy against another), ``similarity`` (decision errors) and the notebooks.

* ``wilson_interval`` -- the Wilson score interval of a binomial proportion (Wilson 1927, JASA 22:209-212); it does
  not collapse at 0 % or 100 % as the normal approximation p +- z sqrt(p (1 - p) / n) does;
* ``two_proportion_test`` -- the pooled two-proportion z-test of two success rates (all episodes of a side pooled);
* ``mcnemar_test`` -- McNemar's exact test of two policies played on the same scenes (paired outcomes);
* ``welch_test`` -- over seeds: Welch's unequal-variance t-test of two sets of per-seed values;
* ``standard_error`` -- of a mean;
* ``detectable_difference`` -- the smallest true difference of two means a test detects with a given power;
* ``bootstrap_difference`` -- a percentile bootstrap interval of a difference of means, resampling whole groups
  (the pushes of one episode) when given them;
* ``p_value_text`` -- a p-value as the tables print it: three decimals, or "< 0.001" where three decimals would
  read 0.000.

**The unit of evidence** (docs/evidence.md). Whether one *training method* trains better agents than another is a
question about training seeds: ``seed_level_comparison`` treats each seed's success rate as one sample (Welch's
t-test and the exact permutation test over seeds), with the interval of the difference from a two-level bootstrap
(seeds, then scenes within a seed: ``two_level_bootstrap``) and the probability of improvement of Agarwal et al.
2021 (``probability_of_improvement``, the definition of their ``rliable`` package). The scene-paired tests
(``mcnemar_test``, ``scene_test``, ``paired_success_test``) measure how sure we are about *fixed* policies: ES
against LES, a heuristic against one trained agent, or one seed's agent against another's.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
from scipy.stats import binomtest, mannwhitneyu, norm, ttest_1samp, ttest_ind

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


def welch_test(values_a, values_b) -> float:
    """Two-sided p-value of Welch's t-test (unequal variances) of two sets of values, e.g. per-seed success rates.

    NaN with fewer than 2 values a side or when neither side varies (the test is undefined); with 3 a side it is
    only a rough guide.
    """
    values_a, values_b = np.asarray(values_a, float), np.asarray(values_b, float)
    if len(values_a) < 2 or len(values_b) < 2 or np.ptp(values_a) + np.ptp(values_b) == 0:
        return math.nan
    with warnings.catch_warnings():       # scipy's precision warning for near-equal values: the p is still right
        warnings.simplefilter("ignore", RuntimeWarning)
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


# --- the training seed as the unit: one training method against another --------------------------------------
BOOTSTRAP_RESAMPLES = 10_000
"""Resamples of the bootstrap intervals over seeds (two-level and probability of improvement)."""


def _outcome_matrix(outcomes) -> list[np.ndarray]:
    """One float array of 0/1 (or any per-scene score) per seed, as a list (seeds may have different scene counts)."""
    seeds = [np.asarray(o, float) for o in outcomes]
    if not seeds or any(o.ndim != 1 or len(o) == 0 for o in seeds):
        raise ValueError("need a non-empty list of seeds, each a non-empty 1-d array of per-scene outcomes")
    return seeds


def _two_level_means(seeds: list[np.ndarray], rng, resamples: int) -> np.ndarray:
    """float (resamples,): the mean outcome of ``resamples`` two-level resamples: seeds drawn with replacement,
    then each drawn seed's scenes drawn with replacement, the mean over the drawn seeds of their scene means."""
    n = len(seeds)
    picks = rng.integers(0, n, (resamples, n))
    # A seed's resampled scene mean: the mean of len(o) draws from its outcomes (drawn for every resample and slot).
    means = np.empty((resamples, n))
    for slot in range(n):
        for k, o in enumerate(seeds):
            rows = picks[:, slot] == k
            count = int(rows.sum())
            if count:
                means[rows, slot] = o[rng.integers(0, len(o), (count, len(o)))].mean(1)
    return means.mean(1)


def two_level_bootstrap(outcomes, confidence: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES,
                        seed: int = 0) -> tuple[float, float]:
    """A percentile interval of a policy's mean success over training seeds, from a two-level bootstrap.

    outcomes: one array (scenes,) of 0/1 successes per training seed. A resample draws the seeds with replacement,
    then the scenes of each drawn seed: the interval covers both the seed-to-seed spread (another training run) and
    the scene noise within a seed. Its ends are means of 0/1 outcomes, so they lie in [0, 1]. With one seed it is
    the plain scene bootstrap of that agent. The same seed gives the same interval.
    """
    seeds = _outcome_matrix(outcomes)
    means = _two_level_means(seeds, np.random.default_rng(seed), resamples)
    alpha = (1 - confidence) / 2
    low, high = np.quantile(means, [alpha, 1 - alpha])
    return (float(low), float(high))


PERMUTATION_SPLITS_MAX = 200_000
"""The most splits ``permutation_test`` enumerates (C(20, 10) = 184 756: up to 10 seeds a side)."""


def permutation_test(values_a, values_b) -> float:
    """Two-sided p-value of the exact permutation test of mean(values_a) - mean(values_b) (e.g. per-seed rates).

    Every split of the pooled values into groups of the two sizes is equally likely under the null hypothesis (the
    method does not matter); p is the share of splits whose |difference of means| is at least the observed one.
    With n a side the smallest p is 2 / C(2n, n): 0.1 with 3 seeds a side, 0.0079 with 5 (``smallest_permutation_p``).
    """
    a, b = np.asarray(values_a, float), np.asarray(values_b, float)
    if len(a) < 1 or len(b) < 1:
        raise ValueError("permutation_test needs at least one value a side")
    if math.comb(len(a) + len(b), len(a)) > PERMUTATION_SPLITS_MAX:
        raise ValueError(f"permutation_test is exact: {len(a)} and {len(b)} values have more than "
                         f"{PERMUTATION_SPLITS_MAX} splits; use welch_test")
    pooled = np.concatenate([a, b])
    observed = abs(a.mean() - b.mean())
    total, count, as_extreme = pooled.sum(), 0, 0
    for group in itertools.combinations(range(len(pooled)), len(a)):
        sum_a = pooled[list(group)].sum()
        difference = abs(sum_a / len(a) - (total - sum_a) / len(b))
        as_extreme += difference >= observed - 1e-12          # ties count (the observed split is one of them)
        count += 1
    return float(as_extreme / count)


def smallest_permutation_p(n_a: int, n_b: int) -> float:
    """The smallest two-sided p-value the exact permutation test can give with n_a and n_b values a side."""
    # With equal sizes the most extreme split and its mirror image are equally extreme: two of them.
    return (2 if n_a == n_b else 1) / math.comb(n_a + n_b, n_a)


def probability_of_improvement(values_a, values_b) -> float:
    """P(a > b) + P(a = b) / 2 for a seed of method a and a seed of method b drawn at random (Agarwal et al. 2021,
    "Deep RL at the Edge of the Statistical Precipice", their Eq. for one task; rliable's
    ``probability_of_improvement``): the Mann-Whitney U statistic divided by n_a n_b. 0.5: no method ahead."""
    a, b = np.asarray(values_a, float), np.asarray(values_b, float)
    if len(a) < 1 or len(b) < 1:
        raise ValueError("probability_of_improvement needs at least one value a side")
    return float(((a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()) / (len(a) * len(b)))


def two_level_difference_interval(outcomes_a, outcomes_b, resamples: int = BOOTSTRAP_RESAMPLES,
                                  seed: int = 0) -> list[float]:
    """The 95 % percentile interval of mean(a) - mean(b) over training seeds: each side's two-level bootstrap
    (``two_level_bootstrap``'s resampling, a's drawn first, then b's, from one generator seeded ``seed``)."""
    a, b = _outcome_matrix(outcomes_a), _outcome_matrix(outcomes_b)
    rng = np.random.default_rng(seed)
    differences = _two_level_means(a, rng, resamples) - _two_level_means(b, rng, resamples)
    low, high = np.quantile(differences, [0.025, 0.975])
    return [float(low), float(high)]


def seed_level_comparison(outcomes_a, outcomes_b, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> dict:
    """Does training method a train better agents than method b? Training seeds are the samples.

    outcomes_a, outcomes_b: per training seed of each method, an array (scenes,) of 0/1 successes. Returns
    difference (mean over seeds of a's rates - b's, a fraction), ci (95 %, two-level bootstrap of each side,
    seeds then scenes, drawn independently for a and b), p (Welch's t-test on the per-seed rates; NaN with fewer
    than 2 seeds a side or no variation), p_permutation (exact, over seeds) with p_permutation_floor (the smallest
    p it can give with these seed counts), probability_of_improvement (of a over b, over seeds) and seeds_a,
    seeds_b.
    """
    a, b = _outcome_matrix(outcomes_a), _outcome_matrix(outcomes_b)
    rates_a, rates_b = np.array([o.mean() for o in a]), np.array([o.mean() for o in b])
    return {"difference": float(rates_a.mean() - rates_b.mean()),
            "ci": two_level_difference_interval(a, b, resamples, seed),
            "p": welch_test(rates_a, rates_b), "p_permutation": permutation_test(rates_a, rates_b),
            "p_permutation_floor": smallest_permutation_p(len(a), len(b)),
            "probability_of_improvement": probability_of_improvement(rates_a, rates_b),
            "seeds_a": len(a), "seeds_b": len(b)}
