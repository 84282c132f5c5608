"""Every figure function runs (saving off) and draws what its data say; the similarity statistics."""

import math
import time

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from singlib import figures
from singlib.env import SingulationEnv
from singlib import stats
from singlib.evaluation import aggregate, compare_success, evaluate
from singlib.agents import make_policy
from singlib.similarity import angle_errors, episode_labels, similarity_analysis, summary
from singlib.stats import bootstrap_difference


@pytest.fixture(scope="module")
def v():
    return SingulationEnv().reset(seed=4)[1]["visual_state"]


@pytest.fixture(scope="module")
def heuristic_results():
    return [evaluate(p, episodes=3, workers=1, progress=False) for p in ("es", "les")]


def test_map_figures(v):
    fig = figures.empty_space_map_figure(v)
    assert len(fig.axes) == 5 + 3                         # five stages, colour bars on ODT, LDM and ESM
    fig = figures.global_vs_local_figure(v)
    assert len(fig.axes) == 3
    plt.close("all")


def test_environment_and_transitions_figures():
    fig = figures.environment_figure(seed=7, action=(0.2, 0.2))
    assert len(fig.axes) == 1 and len(fig.axes[0].patches) >= 3
    fig = figures.transitions_figure(4, {"es": make_policy("es"), "les": make_policy("les")})
    assert len(fig.axes) == 6
    plt.close("all")


def test_success_figure_draws_one_bar_per_policy(heuristic_results):
    fig = figures.success_figure(heuristic_results, paper={"es": (97.9, None)})
    bars = [p for p in fig.axes[0].patches]
    assert len(bars) == 2
    assert bars[0].get_height() == pytest.approx(100 * heuristic_results[0]["success_rate"])
    plt.close(fig)


def test_error_distribution_figure():
    rng = np.random.default_rng(0)
    errors = {(p, h): rng.uniform(0, 1, 50) for p in ("rl", "rl-es", "rl-les") for h in ("es", "les")}
    fig = figures.error_distribution_figure(errors)
    assert len(fig.axes) == 2 and len(fig.axes[0].patches) == 40
    plt.close(fig)


def test_save_figure_writes_png_and_pdf(tmp_path, v):
    paths = figures.save_figure(figures.global_vs_local_figure(v), "gvl", tmp_path)
    assert sorted(p.suffix for p in paths) == [".pdf", ".png"] and all(p.stat().st_size > 1000 for p in paths)
    assert not list(tmp_path.glob(".*tmp*"))
    first = {p.suffix: p.read_bytes() for p in paths}
    time.sleep(1.1)                                         # a creation date would now differ by a second
    again = figures.save_figure(figures.global_vs_local_figure(v), "gvl", tmp_path)
    assert {p.suffix: p.read_bytes() for p in again} == first, "the same figure must give the same bytes (digests)"
    plt.close("all")


def _records(actions, es, les):
    return [{"actions": a, "es_actions": e, "les_actions": l_, "pushes": len(a), "terminal": "singulated"}
            for a, e, l_ in zip(actions, es, les, strict=True)]


def test_angle_errors_per_push_and_first_push():
    records = _records([[[0.0, 0], [0.5, 0]], [[1.0, 0]]], [[[0.0, 0], [0.0, 0]], [[0.0, 0]]],
                       [[[0.5, 0], [0.5, 0]], [[1.0, 0]]])
    np.testing.assert_allclose(angle_errors(records, "es"), [0.0, 0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(angle_errors(records, "les", first_only=True), [0.5, 0.0], atol=1e-12)
    assert list(episode_labels(records)) == [0, 0, 1]
    s = summary(angle_errors(records, "es"))
    assert s["n"] == 3 and s["mean"] == pytest.approx(0.5) and s["fraction_below"] == pytest.approx(1 / 3)


def test_bootstrap_difference_finds_a_real_shift_and_not_a_fake_one():
    rng = np.random.default_rng(1)
    a, b = rng.uniform(0, 0.5, 300), rng.uniform(0.2, 0.7, 300)
    shifted = bootstrap_difference(a, b, resamples=500)
    assert shifted["ci"][1] < 0 and shifted["p_mann_whitney"] < 1e-6
    same = bootstrap_difference(a, rng.uniform(0, 0.5, 300), resamples=500)
    assert same["ci"][0] < 0 < same["ci"][1]


def test_aggregate_over_seeds_and_similarity_analysis():
    def run(policy, wins):
        recs = [{"terminal": "singulated" if i < wins else "fell", "pushes": 2, "actions": [[0.1, 0], [0.2, 0]],
                 "es_actions": [[0.1, 0], [0.9, 0]], "les_actions": [[0.1, 0], [0.2, 0]]} for i in range(10)]
        return {"policy": policy, "episodes": 10, "success_rate": wins / 10, "fell_rate": 1 - wins / 10,
                "terminal_counts": {"singulated": wins}, "records": recs}

    runs = [run("rl", 8), run("rl", 9), run("rl", 7)]
    agg = aggregate(runs)
    assert agg["success_rate"] == pytest.approx(0.8) and agg["seeds"] == 3
    assert agg["success_seed_ci"][0] < 0.8 < agg["success_seed_ci"][1]
    assert agg["success_ci"][0] < 0.8 < agg["success_ci"][1] and agg["episodes"] == 30
    result, _errors = similarity_analysis({"rl": runs, "rl-es": [run("rl-es", 9)], "rl-les": [run("rl-les", 9)]})
    test = result["tests"]["rl_les_minus_rl_es"]
    assert test["difference"] < 0 and test["ci"][1] < 0, "these RL pushes agree with LES, not with ES"
    assert math.isclose(result["per_push"]["rl_vs_les"]["mean"], 0.0, abs_tol=1e-12)


def _aggregate_of(rates, episodes=200):
    return {"success_rate": float(np.mean(rates)), "success_per_seed": list(rates), "episodes": episodes * len(rates)}


def test_compare_success_is_over_seeds():
    from scipy.stats import ttest_ind

    a, b = _aggregate_of([0.95, 0.96, 0.935]), _aggregate_of([0.925, 0.955, 0.94])
    result = compare_success(a, b)
    assert result["difference"] == pytest.approx(a["success_rate"] - b["success_rate"])
    assert result["p_seeds"] == pytest.approx(ttest_ind([0.95, 0.96, 0.935], [0.925, 0.955, 0.94],
                                                        equal_var=False).pvalue)
    assert result["p_permutation"] == stats.permutation_test([0.95, 0.96, 0.935], [0.925, 0.955, 0.94])
    assert result["p_permutation_floor"] == pytest.approx(0.1) and (result["seeds_a"], result["seeds_b"]) == (3, 3)
    big = compare_success(_aggregate_of([0.95, 0.96, 0.94]), _aggregate_of([0.85, 0.86, 0.84]))
    assert big["p_seeds"] < 0.01 and big["probability_of_improvement"] == 1.0
    assert big["p_permutation"] == pytest.approx(0.1), "3 seeds a side: the exact test cannot go lower"


def test_compare_success_degenerate_cases():
    perfect = compare_success(_aggregate_of([1.0]), _aggregate_of([1.0]))
    assert perfect["difference"] == 0.0 and perfect["probability_of_improvement"] == 0.5
    assert math.isnan(perfect["p_seeds"]), "one seed a side: no test over seeds"
    constant = compare_success(_aggregate_of([0.9, 0.9]), _aggregate_of([0.9, 0.9]))
    assert math.isnan(constant["p_seeds"]) and constant["p_permutation"] == 1.0


def test_ablation_figure_draws_a_bar_per_group_and_policy():
    groups = {name: {policy: {c: {"success_per_seed": [0.9, 0.95], "success_rate": 0.925} for c in ("best", "last")}
                     for policy in ("rl", "rl-es", "rl-les")} for name in ("baseline", "other")}
    del groups["other"]["rl-les"]
    fig = figures.ablation_figure(groups, paper={"rl": (89.1,)})
    assert len(fig.axes) == 2
    heights = [bar.get_height() for bar in fig.axes[0].patches]
    assert heights == pytest.approx([92.5] * 5), "3 policies in one group, 2 in the other"
    plt.close(fig)


def test_success_figure_keeps_a_learners_own_policy_and_bounds_the_seed_interval():
    """Notebook 13 puts a learner's policy beside the paper's: it gets its own bar, first, under its name; three
    seeds near 100 % get an interval over seeds that stays below 100 % (a t interval would not)."""
    def run(policy, wins, n=20):
        records = [{"terminal": "singulated" if k < wins else "fell", "pushes": 2} for k in range(n)]
        return {"policy": policy, "success_rate": wins / n, "success_ci": list(stats.wilson_interval(wins, n)),
                "mean_pushes": 2.0, "std_pushes": 0.5, "records": records}

    results = [run("mine", 12), run("es", 19), run("rl", 20), run("rl", 19), run("rl", 14)]
    fig = figures.success_figure(results)
    labels = [tick.get_text() for tick in fig.axes[0].get_xticklabels()]
    assert labels == ["mine", "ES", "RL"]
    rl_bar = [c for c in fig.axes[0].containers if hasattr(c, "errorbar")][2]
    (_, low), (_, top) = rl_bar.errorbar.lines[2][0].get_segments()[0]
    mean = 100 * 53 / 60
    assert 0 <= low < mean < top <= 100.0 and fig.axes[0].patches[2].get_height() == pytest.approx(mean)
    plt.close(fig)


def test_success_figure_with_a_perfect_policy():
    perfect = {"policy": "es", "success_rate": 1.0, "success_ci": [0.72, 1.0], "mean_pushes": 2.0, "std_pushes": 1.0}
    fig = figures.success_figure([perfect])
    assert fig.axes[0].patches[0].get_height() == 100.0
    plt.close(fig)


def test_paper_style_keeps_an_interactive_switch_made_inside_it():
    """The inline backend turns interactive mode on at a notebook's first figure; the style must not undo that."""
    import matplotlib

    before = matplotlib.is_interactive()
    try:
        matplotlib.interactive(False)
        with figures.paper_style():
            matplotlib.interactive(True)
        assert matplotlib.is_interactive()
        width = plt.rcParams["lines.linewidth"]
        with figures.paper_style():
            plt.rcParams["lines.linewidth"] = width + 3
        assert plt.rcParams["lines.linewidth"] == width, "every other rcParam is restored"
    finally:
        matplotlib.interactive(before)


def test_validation_curves_draw_every_seed_and_star_its_best_epoch():
    histories = {"rl": [{"epoch": [1, 2, 3], "validation": [0.80, 0.95, 0.90]},
                        {"epoch": [1, 2, 3], "validation": [0.70, 0.75, 0.85]}],
                 "rl-es": [{"epoch": [1, 2, 3], "validation": [0.90, 0.90, 0.60]}]}
    fig = figures.validation_curves_figure(histories, validation_scenes=200)
    assert [ax.get_title() for ax in fig.axes] == ["RL", "RL-ES"]
    rl = fig.axes[0]
    curves = [line for line in rl.get_lines() if line.get_linestyle() == "-"]
    stars = [line for line in rl.get_lines() if line.get_marker() == "*"]
    assert [list(c.get_ydata()) for c in curves] == [[80.0, 95.0, 90.0], [70.0, 75.0, 85.0]]
    assert [(s.get_xdata()[0], s.get_ydata()[0]) for s in stars] == [(2, 95.0), (3, 85.0)]
    es_star, = [line for line in fig.axes[1].get_lines() if line.get_marker() == "*"]
    assert es_star.get_xdata()[0] == 1, "a tie goes to the first epoch, as the checkpoint rule does"
    assert "200 scenes" in rl.get_ylabel()


def test_the_map_stages_have_colour_bars_and_the_transitions_a_legend(v):
    fig = figures.empty_space_map_figure(v)
    labels = [ax.get_ylabel() for ax in fig.axes[5:]]
    assert len(fig.axes) == 8 and "pixels to the nearest obstacle" in labels and "pixels to the table edge" in labels
    fig = figures.transitions_figure(4, {"es": make_policy("es"), "les": make_policy("les")})
    legend = fig.axes[len(fig.axes) // 2].get_legend()
    texts = [t.get_text() for t in legend.get_texts()]
    assert "ES's first push (p1 to p2)" in texts and "target" in texts
    plt.close("all")


def test_the_success_figure_says_which_lines_are_the_papers(heuristic_results):
    fig = figures.success_figure(heuristic_results, paper={"es": (97.9, 2.5), "les": (98.8, 2.6)})
    assert "black: paper" in fig.axes[0].get_title() and "black: paper" in fig.axes[1].get_title()
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["the paper's value"]
    plain = figures.success_figure(heuristic_results)
    assert "paper" not in plain.axes[1].get_title() and plain.axes[0].get_legend() is None
    plt.close("all")


def test_an_inline_episode_is_large_enough_to_see_and_slow_enough_to_follow():
    from singlib.render import PLAYBACK_SPEED, animate_episode
    from singlib.rollout import episode_frames
    from singlib.sim import FRAME_RATE

    frames, captions = episode_frames(SingulationEnv(record_frames=True), make_policy("es"), scene_seed=4)
    animation = animate_episode(frames, captions, every=2)
    width, height = animation._fig.canvas.get_width_height()
    assert width >= 320 and height >= 320
    assert animation._interval == pytest.approx(1000 * 2 / (FRAME_RATE * PLAYBACK_SPEED))
    assert PLAYBACK_SPEED <= 0.5                           # a 1.4 s episode plays in 2.8 s or more
    assert animate_episode(frames, captions, every=2, speed=1)._interval == pytest.approx(1000 * 2 / FRAME_RATE)
    with pytest.raises(ValueError, match="speed must be > 0"):
        animate_episode(frames, captions, speed=0)


def test_distance_to_contour_is_public_and_is_the_odt():
    from singlib.heuristics import contour_image, distance_to_contour, obstacle_distance_map, obstacle_mask
    mask = obstacle_mask(SingulationEnv().reset(seed=4)[1]["visual_state"])
    np.testing.assert_array_equal(distance_to_contour(contour_image(mask)), obstacle_distance_map(mask))
    assert np.all(np.isinf(distance_to_contour(np.zeros((4, 5), bool))))


def test_a_long_episode_embeds_at_most_max_frames():
    from singlib.render import show_episode
    from singlib.rollout import episode_frames

    frames, captions = episode_frames(SingulationEnv(record_frames=True), make_policy("random"), scene_seed=4)
    html = show_episode(frames, captions, every=1, max_frames=10, inches=1).data
    assert 10 <= html.count("data:image/png;base64") <= 11            # every n-th frame and the last one
    short = show_episode(frames[:5], captions[:5], every=1, inches=1).data
    assert short.count("data:image/png;base64") == 5


def test_every_policy_has_its_own_colour_and_the_shift_figure_draws_the_agents_beyond_the_paper():
    from singlib.agents import POLICY_LABELS, POLICY_NAMES

    assert set(figures.POLICY_COLOURS) == set(POLICY_NAMES)
    assert len(set(figures.POLICY_COLOURS.values())) == len(figures.POLICY_COLOURS)
    rows = [{"policy": policy, "shift": shift, "level": level, "success_rate": 0.9, "success_ci": [0.85, 0.94]}
            for policy in POLICY_NAMES for shift, level in ((None, None), ("obstacles", 2.0))]
    fig = figures.shift_figure(rows)
    labels = fig.legends[0].get_texts()
    assert [t.get_text() for t in labels] == [POLICY_LABELS[p] for p in figures.POLICY_COLOURS]
    assert set(POLICY_LABELS) == set(POLICY_NAMES)
    plt.close(fig)


def test_the_shift_figures_legend_fills_the_empty_panels_of_its_last_line():
    from singlib.shifts import SHIFTS

    names = list(SHIFTS)[:6]                              # 4 panels on the first line, 2 on the second
    rows = [{"policy": "es", "shift": None, "level": None, "success_rate": 0.9, "success_ci": [0.85, 0.94]}]
    rows += [{"policy": "es", "shift": name, "level": SHIFTS[name].identity, "success_rate": 0.8,
              "success_ci": [0.75, 0.85]} for name in names]
    fig = figures.shift_figure(rows)
    fig.canvas.draw()
    hidden = [ax for ax in fig.axes if not ax.axison]
    assert len(hidden) == 2
    box = fig.legends[0].get_window_extent().transformed(fig.transFigure.inverted())
    left = min(ax.get_position().x0 for ax in hidden)
    bottom = max(ax.get_position().y1 for ax in hidden)
    assert box.x0 >= left and box.y1 <= bottom                   # inside the two empty slots, not over a panel
    plt.close(fig)


def test_the_beyond_figure_draws_each_policys_mean_interval_and_seeds_and_shades_only_the_new_agents():
    def agg(rate, seeds):
        return {"success_rate": rate, "success_ci": [rate - 0.05, min(rate + 0.03, 1.0)], "seeds": len(seeds),
                "success_per_seed": seeds}

    best = {"es": agg(0.99, [0.99]), "rl": agg(0.95, [0.94, 0.95, 0.96]), "bc-les": agg(0.9, [0.8, 0.9, 1.0]),
            "rl-bc-es": agg(0.97, [0.97, 0.97, 0.97])}
    fig = figures.beyond_success_figure({"aggregates": best, "aggregates_last": {"rl": agg(0.9, [0.9, 0.9])}})
    left, right = fig.axes
    assert [t.get_text() for t in left.get_xticklabels()] == ["ES", "RL", "BC-LES", "RL+BC-ES"]
    assert [t.get_text() for t in right.get_xticklabels()] == ["RL"]
    means = [line.get_ydata()[0] for line in left.lines if line.get_marker() == "o" and line.get_mfc() != "none"]
    assert means == pytest.approx([99, 95, 90, 97])
    seeds = [list(line.get_ydata()) for line in left.lines if line.get_mfc() == "none"]
    assert seeds == [pytest.approx([94, 95, 96]), pytest.approx([80, 90, 100]), pytest.approx([97, 97, 97])]
    (shade,) = [p for p in left.patches if p.get_zorder() == -1]
    x0, x1 = shade.get_x(), shade.get_x() + shade.get_width()
    assert (x0, x1) == pytest.approx((1.5, 3.5))                      # BC-LES and RL+BC-ES, not ES or RL
    assert not [p for p in right.patches if p.get_zorder() == -1]    # no new agent in the last-epoch panel
    plt.close(fig)
