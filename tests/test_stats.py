"""singlib.stats: each statistic against SciPy or the formula by hand, its edge cases, and the committed results
recomputed bit for bit (the statistics moved into one module without changing a number)."""

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest, mannwhitneyu, norm, ttest_ind

from singlib import stats
from singlib.evaluation import aggregate, compare_success
from singlib.files import read_json
from singlib.reproduce import load_evaluations
from singlib.similarity import similarity_analysis

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("successes, trials", [(0, 10), (3, 7), (50, 100), (197, 200), (200, 200), (1, 1)])
def test_wilson_interval_is_scipys_wilson_interval(successes, trials):
    ours = stats.wilson_interval(successes, trials, z=norm.ppf(0.975))
    theirs = binomtest(successes, trials).proportion_ci(0.95, method="wilson")
    assert ours == pytest.approx((theirs.low, theirs.high), abs=1e-12)


def test_wilson_interval_edges():
    assert stats.wilson_interval(0, 0) == (0.0, 1.0)
    assert stats.wilson_interval(10, 10)[1] == 1.0 and stats.wilson_interval(0, 10)[0] == 0.0
    low, high = stats.wilson_interval(198, 200)
    assert 0.96 < low < 0.99 < high < 1.0


def test_two_proportion_test_by_hand():
    pa, na, pb, nb = 0.95, 200, 0.90, 300
    pooled = (pa * na + pb * nb) / (na + nb)
    z = (pa - pb) / math.sqrt(pooled * (1 - pooled) * (1 / na + 1 / nb))
    assert stats.two_proportion_test(pa, na, pb, nb) == pytest.approx(2 * norm.sf(z), rel=1e-12)
    assert stats.two_proportion_test(pb, nb, pa, na) == stats.two_proportion_test(pa, na, pb, nb)
    assert stats.two_proportion_test(1.0, 50, 1.0, 80) == 1.0 == stats.two_proportion_test(0.0, 50, 0.0, 80)


def test_mcnemar_test_by_hand_and_the_shift_study_recomputed():
    # every one of 6 discordant scenes is a's: two-sided exact p = 2 * 0.5**6; symmetric; no discordant scene: 1
    assert stats.mcnemar_test(6, 0) == pytest.approx(2 * 0.5 ** 6, abs=1e-15) == stats.mcnemar_test(0, 6)
    assert stats.mcnemar_test(0, 0) == 1.0 and stats.mcnemar_test(1, 0) == 1.0 and stats.mcnemar_test(5, 5) == 1.0
    assert stats.mcnemar_test(18, 2) == pytest.approx(2 * sum(math.comb(20, k) for k in range(3)) / 2 ** 20, rel=1e-12)
    for bad in ((-1, 3), (2.5, 1)):
        with pytest.raises(ValueError, match="two counts of scenes"):
            stats.mcnemar_test(*bad)
    study = json.loads((ROOT / "results" / "shift" / "results.json").read_text(encoding="utf-8"))
    assert study["pairs"]
    for pair in study["pairs"]:
        assert stats.mcnemar_test(pair["only_heuristic"], pair["only_agent"]) == pair["p_value"]


def test_scene_test_is_a_one_sample_t_test_and_1_without_any_difference():
    from scipy.stats import ttest_1samp

    differences = [1, 0, 0.5, 1, -1 / 3, 0, 1]
    assert stats.scene_test(differences) == ttest_1samp(differences, 0.0).pvalue
    assert stats.scene_test([0, 0, 0]) == 1.0 and stats.scene_test([1, 1, 1]) == 0.0
    with pytest.raises(ValueError, match="at least 2 differences"):
        stats.scene_test([0.5])


def test_welch_test_is_scipys_and_undefined_without_two_varying_values_a_side():
    a, b = [0.91, 0.88, 0.93], [0.86, 0.90, 0.84, 0.85]
    assert stats.welch_test(a, b) == ttest_ind(a, b, equal_var=False).pvalue
    assert math.isnan(stats.welch_test([0.9], [0.8, 0.85]))
    assert math.isnan(stats.welch_test([0.9, 0.9], [0.8, 0.8]))


def test_two_level_bootstrap_stays_in_0_1_and_widens_with_the_seed_spread():
    steady = [np.arange(200) < 188 for _ in range(3)]                 # three seeds at 94 %
    spread = [np.arange(200) < k for k in (170, 188, 200)]            # 85, 94, 100 %: the same mean of 93 %
    low, high = stats.two_level_bootstrap(steady, resamples=4000)
    assert 0 <= low < 0.94 < high <= 1
    wide = stats.two_level_bootstrap(spread, resamples=4000)
    assert wide[0] >= 0 and wide[1] <= 1 and wide[1] - wide[0] > 2 * (high - low)
    assert stats.two_level_bootstrap([np.ones(50)]) == (1.0, 1.0), "every outcome a success: the interval is [1, 1]"
    assert stats.two_level_bootstrap(spread, resamples=500) == stats.two_level_bootstrap(spread, resamples=500)
    with pytest.raises(ValueError, match="non-empty"):
        stats.two_level_bootstrap([])


def test_permutation_test_by_enumeration_and_its_floor():
    # 3 a side: C(6, 3) = 20 splits; the observed split and its mirror are the two most extreme ones
    assert stats.permutation_test([0.97, 0.98, 0.99], [0.90, 0.91, 0.92]) == pytest.approx(2 / 20)
    assert stats.smallest_permutation_p(3, 3) == pytest.approx(0.1)
    assert stats.smallest_permutation_p(5, 5) == pytest.approx(2 / 252)
    assert stats.smallest_permutation_p(2, 3) == pytest.approx(1 / 10)
    assert stats.permutation_test([0.9, 0.9], [0.9, 0.9]) == 1.0
    values = [0.91, 0.95, 0.93, 0.96, 0.90]
    others = [0.92, 0.94, 0.89, 0.93, 0.91]
    pooled = np.array(values + others)
    observed = abs(np.mean(values) - np.mean(others))
    by_hand = np.mean([abs(pooled[list(g)].mean() - np.delete(pooled, list(g)).mean()) >= observed - 1e-12
                       for g in itertools.combinations(range(10), 5)])
    assert stats.permutation_test(values, others) == pytest.approx(by_hand)
    with pytest.raises(ValueError, match="exact"):
        stats.permutation_test(np.zeros(12), np.ones(12))


def test_probability_of_improvement_is_rliables_definition():
    # Agarwal et al. 2021 (rliable.metrics.probability_of_improvement, one task): Mann-Whitney U / (n m), ties 1/2
    a, b = [0.95, 0.93, 0.97], [0.90, 0.93, 0.96, 0.92]
    u = mannwhitneyu(a, b, alternative="greater").statistic
    assert stats.probability_of_improvement(a, b) == pytest.approx(u / 12)
    assert stats.probability_of_improvement(a, a) == 0.5
    assert stats.probability_of_improvement([1.0], [0.0]) == 1.0


def test_seed_level_comparison_counts_seeds_not_scenes():
    """Three seeds a side, 200 scenes each, a 6-point gap on average but a wide seed spread: pooling the 600 scenes
    a side calls it certain; the seeds do not."""
    a = [np.arange(200) < k for k in (200, 196, 168)]                  # 100, 98, 84 %
    b = [np.arange(200) < k for k in (176, 178, 174)]                  # 88, 89, 87 %
    c = stats.seed_level_comparison(a, b, resamples=4000)
    assert c["difference"] == pytest.approx((0.94 - 0.88), abs=1e-12)
    assert c["p"] == pytest.approx(ttest_ind([1.0, 0.98, 0.84], [0.88, 0.89, 0.87], equal_var=False).pvalue)
    assert c["p"] > 0.05 and c["p_permutation"] >= c["p_permutation_floor"] == pytest.approx(0.1)
    pooled = stats.two_proportion_test(0.94, 600, 0.88, 600)
    assert pooled < 0.001, "the pooled scenes would call it certain"
    assert c["ci"][0] < c["difference"] < c["ci"][1] and c["ci"][0] >= -1 and c["ci"][1] <= 1
    assert (c["seeds_a"], c["seeds_b"]) == (3, 3)
    assert c["probability_of_improvement"] == pytest.approx(stats.probability_of_improvement(
        [1.0, 0.98, 0.84], [0.88, 0.89, 0.87]))


def test_standard_error():
    assert stats.standard_error([1.0, 2.0, 3.0]) == pytest.approx(1 / math.sqrt(3))
    assert math.isnan(stats.standard_error([1.0]))


def test_detectable_difference_is_the_power_of_a_z_test():
    sd, n = 0.02, 3
    delta = stats.detectable_difference(sd, n)
    se = sd * math.sqrt(2 / n)
    power = norm.sf(norm.ppf(0.975) - delta / se) + norm.cdf(-norm.ppf(0.975) - delta / se)
    assert power == pytest.approx(0.8, abs=1e-3)       # the far tail adds a hair above 0.8
    assert stats.detectable_difference(sd, 4 * n) == pytest.approx(delta / 2)
    for bad in ((-1, 3), (0.02, 0), (0.02, 3, 1.5), (0.02, 3, 0.05, 0.0)):
        with pytest.raises(ValueError, match="need sd >= 0"):
            stats.detectable_difference(*bad)


def test_bootstrap_difference_is_seeded_and_resamples_whole_groups():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 1, 200), rng.uniform(0.1, 1.1, 200)
    first, again = stats.bootstrap_difference(a, b, 400), stats.bootstrap_difference(a, b, 400)
    assert first == again and first["ci"][0] < first["difference"] < first["ci"][1] < 0
    # the same values in 20 groups of 10 identical ones: only 20 independent draws, a wider interval
    groups = np.repeat(np.arange(20), 10)
    grouped_a, grouped_b = np.repeat(a[:20], 10), np.repeat(b[:20], 10)
    narrow = stats.bootstrap_difference(grouped_a, grouped_b, 400)
    wide = stats.bootstrap_difference(grouped_a, grouped_b, 400, groups_a=groups, groups_b=groups)
    assert np.ptp(wide["ci"]) > 2 * np.ptp(narrow["ci"])


@pytest.mark.parametrize("run, checkpoint, stored", [("cpu-budget", "best", "aggregates.json"),
                                                     ("paper", "last", "aggregates_last.json")])
def test_the_committed_aggregates_and_similarity_are_recomputed_bit_for_bit(run, checkpoint, stored):
    folder = ROOT / "results" / run
    evaluations = load_evaluations(folder / "evaluations", checkpoint,
                                   policies=("es", "les", "rl", "rl-es", "rl-les"))
    aggregates = {p: aggregate(r) for p, r in evaluations.items()}
    assert json.dumps(aggregates, sort_keys=True) == json.dumps(read_json(folder / stored, "aggregates"),
                                                                sort_keys=True)
    if checkpoint == "best":
        similarity, _ = similarity_analysis(evaluations)
        assert json.dumps(similarity, sort_keys=True) == json.dumps(read_json(folder / "similarity.json",
                                                                              "similarity"), sort_keys=True)
        c = compare_success(aggregates["rl-es"], aggregates["rl"])
        assert c["difference"] == aggregates["rl-es"]["success_rate"] - aggregates["rl"]["success_rate"]
        assert c["seeds_a"] == c["seeds_b"] == len(evaluations["rl"])
