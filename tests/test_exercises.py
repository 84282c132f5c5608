"""The graders of the course (singlib.exercises): they pass the library's answer and the shipped solutions, say
"not attempted" to the notebooks' stubs, and catch the plausible wrong answers below, each with a message that
shows the failing input, the expected and obtained values and a hint; and they are kind: a time limit per case,
the learner's own exception at the learner's line, hints in steps, no grader frame in what the learner sees (plain
Python and an IPython kernel), every odd value guarded, the conventions of the statements enforced.
"""

import copy
import dataclasses
import itertools
import json
import math
import re
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import shapely
from scipy.ndimage import distance_transform_edt
from scipy.stats import binomtest, chi2, norm, ttest_ind

from singlib.exercises import (EXERCISES, FAILED, NOT_ATTEMPTED, PASSED, RAISED, TIMED_OUT, CheckUsageError,
                               ExerciseFailed, check, framework, hint)
from singlib.exercises.compare import ABSOLUTE_TOLERANCE, RELATIVE_TOLERANCE, TOLERANCE, two_numbers
from singlib.exercises.mistakes import DEGREES, PERCENT
from singlib.heuristics import contour_image

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "notebooks" / "solutions"
TAG = "exercise:"


def load_function(source: str, name: str):
    namespace = {}
    exec(compile(source, f"<{name}>", "exec"), namespace)
    return namespace[name]


def tagged_cells() -> dict[str, tuple[str, str]]:
    """exercise name -> (notebook stem, source of its stub cell), from the cells tagged 'exercise:<name>'."""
    found = {}
    for path in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        for cell in json.loads(path.read_text(encoding="utf-8"))["cells"]:
            for tag in cell.get("metadata", {}).get("tags", []):
                if tag.startswith(TAG):
                    name = tag[len(TAG):]
                    assert name not in found, f"exercise {name} is in two cells"
                    found[name] = (path.stem, "".join(cell["source"]))
    return found


# --------------------------------------------------------------------------- plausible wrong answers
def ldm_of_the_released_code(shape):
    """min(i, n - i, j, n - j): the authors' form, half a pixel off on two sides."""
    rows, cols = shape
    r, c = np.arange(rows), np.arange(cols)
    return np.minimum(np.minimum(r, rows - r)[:, None], np.minimum(c, cols - c)[None, :]).astype(float)


def ldm_square_only(shape):
    """Uses the number of rows for both axes: right on square images only."""
    n = shape[0]
    r = np.arange(n) + 0.5
    d = np.minimum(r, n - r)
    return np.minimum(d[:, None], d[None, :])


def odt_to_every_obstacle_pixel(mask):
    """The distance to the nearest obstacle pixel: 0 inside obstacles instead of growing again."""
    if not mask.any():
        return np.full(mask.shape, np.inf)
    return distance_transform_edt(~mask)


def odt_city_block(mask):
    """|drow| + |dcol| to the nearest contour pixel: not Euclidean."""
    contour = np.argwhere(contour_image(mask))
    if len(contour) == 0:
        return np.full(mask.shape, np.inf)
    pixels = np.argwhere(np.ones(mask.shape, bool))
    return np.abs(pixels[:, None] - contour[None]).sum(2).min(1).reshape(mask.shape).astype(float)


def odt_zero_without_obstacles(mask):
    """Right, except a map without obstacles gives 0 instead of +inf."""
    contour = np.argwhere(contour_image(mask))
    if len(contour) == 0:
        return np.zeros(mask.shape)
    pixels = np.argwhere(np.ones(mask.shape, bool))
    return np.sqrt(((pixels[:, None] - contour[None]) ** 2).sum(2).min(1)).reshape(mask.shape)


def greedy_best_pixel(esm, centroid, threshold):
    """The map's maximum, not the nearest good pixel."""
    if not (esm > threshold).any():
        return None
    return tuple(int(v) for v in np.unravel_index(np.argmax(esm), esm.shape))


def nearest_at_or_above(esm, centroid, threshold):
    """>= threshold instead of >."""
    candidates = np.argwhere(esm >= threshold)
    if len(candidates) == 0:
        return None
    return tuple(int(v) for v in candidates[np.argmin(((candidates - centroid) ** 2).sum(1))])


def nearest_last_of_ties(esm, centroid, threshold):
    """Breaks ties toward the last pixel in row-major order."""
    candidates = np.argwhere(esm > threshold)[::-1]
    if len(candidates) == 0:
        return None
    return tuple(int(v) for v in candidates[np.argmin(((candidates - centroid) ** 2).sum(1))])


def angle_without_the_y_flip(best_pixel, centroid):
    """Forgets that rows grow with -y: a sign error."""
    return math.atan2(best_pixel[0] - centroid[0], best_pixel[1] - centroid[1])


def angle_toward_the_centroid(best_pixel, centroid):
    """From p* to the centroid: the opposite push."""
    return math.atan2(-(centroid[0] - best_pixel[0]), centroid[1] - best_pixel[1])


def window_of_fixed_size(centroid, n, window_fraction):
    """int() around the centre with a fixed side: a pixel too many or too few, depending on where o falls."""
    half = int(n * math.sqrt(window_fraction) / 2)
    r, c = int(centroid[0]), int(centroid[1])
    return (max(r - half, 0), min(r + half, n), max(c - half, 0), min(c + half, n))


def window_closed_end(centroid, n, window_fraction):
    """Off by one: the last index used as a half-open end."""
    half = n * math.sqrt(window_fraction) / 2
    out = []
    for centre in centroid:
        out += [max(math.ceil(centre - half), 0), min(math.floor(centre + half), n)]
    return tuple(out)


def window_not_cut(centroid, n, window_fraction):
    """Not cut at the image border."""
    half = n * math.sqrt(window_fraction) / 2
    out = []
    for centre in centroid:
        out += [math.ceil(centre - half), math.floor(centre + half) + 1]
    return tuple(out)


def weights_inverse_frequency(codes):
    """1 / f instead of 1 / sqrt(f)."""
    f = np.bincount(np.asarray(codes).ravel(), minlength=3)[:3] / np.asarray(codes).size
    w = np.where(f > 0, 1 / np.maximum(f, 1e-12), 0)
    return w / (f * w).sum()


def weights_not_normalised(codes):
    """1 / sqrt(f) without the scaling to an average pixel weight of 1."""
    f = np.bincount(np.asarray(codes).ravel(), minlength=3)[:3] / np.asarray(codes).size
    return np.where(f > 0, 1 / np.sqrt(np.maximum(f, 1e-12)), 0)


def singulated_by_centres(boxes, distance):
    """Centre distance minus the two half-lengths, as if the boxes were discs."""
    t = boxes[0]
    return all(math.hypot(b.x - t.x, b.y - t.y) - b.half_length - t.half_length > distance for b in boxes[1:])


def singulated_at_or_beyond(boxes, distance):
    """>= distance instead of >."""
    target = shapely.Polygon(boxes[0].corners())
    return all(shapely.distance(target, shapely.Polygon(b.corners())) >= distance for b in boxes[1:])


def singulated_from_the_nearest_centre_only(boxes, distance):
    """Checks only the obstacle whose centre is nearest."""
    if len(boxes) == 1:
        return True
    t = boxes[0]
    nearest = min(boxes[1:], key=lambda b: math.hypot(b.x - t.x, b.y - t.y))
    return shapely.distance(shapely.Polygon(t.corners()), shapely.Polygon(nearest.corners())) > distance


def reward_sign_error(theta_p, theta_h, ending, max_steps):
    """(-1 + e) / (2 T): an aligned push costs more than an opposite one."""
    if ending in ("singulated", "fell"):
        return 1.0 if ending == "singulated" else -1.0
    return (-1 + (1 - math.cos(abs(theta_h - theta_p))) / 2) / (2 * max_steps)


def reward_invalid_is_terminal(theta_p, theta_h, ending, max_steps):
    """An invalid push gets -1 like a fall."""
    if ending == "singulated":
        return 1.0
    if ending in ("fell", "invalid"):
        return -1.0
    return (-1 - (1 - math.cos(abs(theta_h - theta_p))) / 2) / (2 * max_steps)


def reward_without_the_half(theta_p, theta_h, ending, max_steps):
    """e = 1 - cos instead of (1 - cos) / 2."""
    if ending in ("singulated", "fell"):
        return 1.0 if ending == "singulated" else -1.0
    return (-1 - (1 - math.cos(abs(theta_h - theta_p)))) / (2 * max_steps)


def target_done_includes_truncated(reward, terminated, truncated, next_q, gamma):
    """done = terminated or truncated: the time limit treated as the end of the world."""
    done = np.asarray(terminated) | np.asarray(truncated)
    return reward + gamma * (1 - done) * next_q


def target_done_and_truncated_swapped(reward, terminated, truncated, next_q, gamma):
    """Uses truncated where terminated belongs."""
    return reward + gamma * (1 - np.asarray(truncated, float)) * next_q


def target_without_gamma(reward, terminated, truncated, next_q, gamma):
    """Forgets the discount."""
    return reward + (1 - np.asarray(terminated, float)) * next_q


def polyak_swapped(target_params, online_params, polyak):
    """The released code's direction: the target takes polyak of the ONLINE net."""
    return [polyak * o + (1 - polyak) * t for t, o in zip(target_params, online_params, strict=True)]


def polyak_hard_copy(target_params, online_params, polyak):
    """Copies the online net: no target network at all."""
    return [o.copy() for o in online_params]


def wald_interval(successes, trials, z):
    """The normal approximation p +- z sqrt(p (1 - p) / n), cut to [0, 1]."""
    if trials == 0:
        return 0.0, 1.0
    p = successes / trials
    half = z * math.sqrt(p * (1 - p) / trials)
    return max(0.0, p - half), min(1.0, p + half)


def wilson_without_trials_check(successes, trials, z):
    """Right for trials > 0, divides by zero without trials."""
    p = successes / trials
    d = 1 + z * z / trials
    centre, half = (p + z * z / (2 * trials)) / d, z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials ** 2)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


def two_proportion_unpooled(successes_a, trials_a, successes_b, trials_b):
    """The unpooled standard error sqrt(pa (1 - pa) / na + pb (1 - pb) / nb)."""
    pa, pb = successes_a / trials_a, successes_b / trials_b
    se = math.sqrt(pa * (1 - pa) / trials_a + pb * (1 - pb) / trials_b)
    return pa - pb, 1.0 if se == 0 else 2 * norm.sf(abs(pa - pb) / se)


def two_proportion_one_sided(successes_a, trials_a, successes_b, trials_b):
    """A one-sided p-value."""
    pa, pb = successes_a / trials_a, successes_b / trials_b
    pooled = (successes_a + successes_b) / (trials_a + trials_b)
    if pooled in (0, 1):
        return pa - pb, 1.0
    return pa - pb, norm.sf(abs(pa - pb) / math.sqrt(pooled * (1 - pooled) * (1 / trials_a + 1 / trials_b)))


def two_proportion_b_minus_a(successes_a, trials_a, successes_b, trials_b):
    """The difference the wrong way round."""
    difference, p = two_proportion_one_sided(successes_a, trials_a, successes_b, trials_b)
    return -difference, min(1.0, 2 * p)


def error_linear_in_the_angle(theta_p, theta_h):
    """|theta_h - theta_p| / pi, not wrapped."""
    return abs(theta_h - theta_p) / math.pi


def error_sign_error(theta_p, theta_h):
    """(1 + cos) / 2: 1 for the same direction."""
    return (1 + math.cos(theta_h - theta_p)) / 2


def detectable_one_group(sd, n_per_side, alpha, power):
    """sd / sqrt(n): the standard error of one mean, not of a difference of two."""
    return (norm.ppf(1 - alpha / 2) + norm.ppf(power)) * sd / math.sqrt(n_per_side)


def detectable_one_sided(sd, n_per_side, alpha, power):
    """z_{1 - alpha} instead of z_{1 - alpha / 2}."""
    return (norm.ppf(1 - alpha) + norm.ppf(power)) * sd * math.sqrt(2 / n_per_side)


def detectable_without_power(sd, n_per_side, alpha, power):
    """Only the significance quantile: 50 % power."""
    return norm.ppf(1 - alpha / 2) * sd * math.sqrt(2 / n_per_side)


def _discordant(singulated_a, singulated_b):
    a, b = np.asarray(singulated_a, bool), np.asarray(singulated_b, bool)
    return int(np.sum(a & ~b)), int(np.sum(b & ~a)), len(a)


def mcnemar_unpaired(singulated_a, singulated_b):
    """The pooled two-proportion z-test of the two rates: ignores that the scenes are the same."""
    n = len(singulated_a)
    rate_a, rate_b = float(np.mean(singulated_a)), float(np.mean(singulated_b))
    pooled = (rate_a + rate_b) / 2
    if pooled in (0, 1):
        return rate_a - rate_b, 1.0
    return rate_a - rate_b, 2 * norm.sf(abs(rate_a - rate_b) / math.sqrt(pooled * (1 - pooled) * 2 / n))


def mcnemar_one_sided(singulated_a, singulated_b):
    """A one-sided binomial test (a better than b)."""
    only_a, only_b, n = _discordant(singulated_a, singulated_b)
    p = binomtest(only_a, only_a + only_b, 0.5, alternative="greater").pvalue if only_a + only_b else 1.0
    return (only_a - only_b) / n, float(p)


def mcnemar_over_every_scene(singulated_a, singulated_b):
    """only_a out of all n scenes: the concordant scenes counted as if they were b's."""
    only_a, only_b, n = _discordant(singulated_a, singulated_b)
    return (only_a - only_b) / n, float(binomtest(only_a, n, 0.5).pvalue)


def mcnemar_chi_square(singulated_a, singulated_b):
    """The textbook large-sample statistic (|b - c| - 1)^2 / (b + c) against chi-square(1): not exact."""
    only_a, only_b, n = _discordant(singulated_a, singulated_b)
    if only_a + only_b == 0:
        return 0.0, 1.0
    statistic = (abs(only_a - only_b) - 1) ** 2 / (only_a + only_b)
    return (only_a - only_b) / n, float(chi2.sf(statistic, 1))


def mcnemar_b_minus_a(singulated_a, singulated_b):
    """The difference the wrong way round."""
    only_a, only_b, n = _discordant(singulated_a, singulated_b)
    p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    return (only_b - only_a) / n, float(p)


def _mcnemar_p(a, b):
    only_a, only_b, _ = _discordant(a, b)
    return binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0


def method_tests_scene_pairs_twice(successes_a, successes_b):
    """Both answers from the pooled (scene, seed) pairs: the seeds never become the unit."""
    a, b = np.asarray(successes_a, bool).ravel(), np.asarray(successes_b, bool).ravel()
    p = float(_mcnemar_p(a, b))
    return p, p


def method_tests_student(successes_a, successes_b):
    """Student's t-test (equal variances assumed) on the per-seed rates."""
    a, b = np.asarray(successes_a, bool), np.asarray(successes_b, bool)
    return float(_mcnemar_p(a.ravel(), b.ravel())), float(ttest_ind(a.mean(1), b.mean(1)).pvalue)


def method_tests_first_seed_only(successes_a, successes_b):
    """McNemar's test on the first seed's scenes only."""
    a, b = np.asarray(successes_a, bool), np.asarray(successes_b, bool)
    return float(_mcnemar_p(a[0], b[0])), float(ttest_ind(a.mean(1), b.mean(1), equal_var=False).pvalue)


def method_tests_over_scenes(successes_a, successes_b):
    """Welch's test over every (scene, seed) outcome instead of over the seeds' rates."""
    a, b = np.asarray(successes_a, bool), np.asarray(successes_b, bool)
    return float(_mcnemar_p(a.ravel(), b.ravel())), float(ttest_ind(a.ravel(), b.ravel(), equal_var=False).pvalue)


WRONG = {
    "limits_distance_map": [ldm_of_the_released_code, ldm_square_only],
    "obstacle_distance_brute_force": [odt_to_every_obstacle_pixel, odt_city_block, odt_zero_without_obstacles],
    "nearest_candidate": [greedy_best_pixel, nearest_at_or_above, nearest_last_of_ties],
    "es_angle": [angle_without_the_y_flip, angle_toward_the_centroid],
    "les_window": [window_of_fixed_size, window_closed_end, window_not_cut],
    "class_weights": [weights_inverse_frequency, weights_not_normalised],
    "is_singulated": [singulated_by_centres, singulated_at_or_beyond, singulated_from_the_nearest_centre_only],
    "shaped_reward": [reward_sign_error, reward_invalid_is_terminal, reward_without_the_half],
    "critic_target": [target_done_includes_truncated, target_done_and_truncated_swapped, target_without_gamma],
    "soft_update": [polyak_swapped, polyak_hard_copy],
    "wilson_interval": [wald_interval, wilson_without_trials_check],
    "two_proportion_test": [two_proportion_unpooled, two_proportion_one_sided, two_proportion_b_minus_a],
    "decision_error": [error_linear_in_the_angle, error_sign_error],
    "detectable_difference": [detectable_one_group, detectable_one_sided, detectable_without_power],
    "mcnemar_test": [mcnemar_unpaired, mcnemar_one_sided, mcnemar_over_every_scene, mcnemar_chi_square,
                     mcnemar_b_minus_a],
    "method_tests": [method_tests_scene_pairs_twice, method_tests_student, method_tests_first_seed_only,
                     method_tests_over_scenes],
}
RAISING = {wilson_without_trials_check}
"""The wrong answers that raise on a case (ZeroDivisionError) instead of returning a wrong value."""
WRONG_CASES = [(name, wrong) for name, wrongs in WRONG.items() for wrong in wrongs]


# --------------------------------------------------------------------------- the registry and the notebooks
def test_the_course_has_at_least_12_exercises_over_6_notebooks():
    assert len(EXERCISES) >= 12
    assert len({e.notebook for e in EXERCISES.values()}) >= 6
    assert set(WRONG) == set(EXERCISES), "every exercise has plausible wrong answers below"
    for name, exercise in EXERCISES.items():
        assert exercise.name == name and "\n" not in exercise.statement and exercise.hints
        assert (ROOT / "notebooks" / f"{exercise.notebook}.ipynb").exists(), exercise.notebook


def test_every_exercise_has_one_stub_cell_in_its_notebook_and_a_solution_apart():
    cells = tagged_cells()
    assert set(cells) == set(EXERCISES)
    for name, (notebook, source) in cells.items():
        assert notebook == EXERCISES[name].notebook, name
        assert f"def {name}(" in source
        assert (SOLUTIONS / f"{name}.py").exists(), name
        solution = (SOLUTIONS / f"{name}.py").read_text(encoding="utf-8")
        assert solution.strip() not in source, f"the notebook cell of {name} holds its solution"


@pytest.mark.parametrize("name", list(EXERCISES))
def test_the_reference_and_the_solution_pass(name, capsys):
    exercise = EXERCISES[name]
    assert exercise.run(exercise.reference).status == PASSED
    solution = load_function((SOLUTIONS / f"{name}.py").read_text(encoding="utf-8"), name)
    check(name, solution, picture=False)
    assert capsys.readouterr().out == f"✓ {name}: {len(exercise.cases)} cases passed\n"
    assert len(exercise.cases) >= 15


@pytest.mark.parametrize("name", list(EXERCISES))
def test_the_notebook_stub_is_not_attempted_yet(name, capsys):
    _, source = tagged_cells()[name]
    stub = load_function(source, name)
    check(name, stub, picture=False)                 # prints, does not raise
    out = capsys.readouterr().out
    assert out.startswith(f"○ {name}: not attempted yet (") and out.count("\n") == 1


@pytest.mark.parametrize("name", list(EXERCISES))
def test_an_ellipsis_body_is_not_attempted_yet(name):
    def stub(*args):
        ...
    assert EXERCISES[name].run(stub).status == NOT_ATTEMPTED

    def documented_stub(*args):
        """What the notebook's cell says the function does."""
        pass
    assert EXERCISES[name].run(documented_stub).status == NOT_ATTEMPTED


@pytest.mark.parametrize("name", list(EXERCISES))
def test_a_body_that_forgets_return_is_told_so(name):
    """An attempt that computes and prints, or computes and drops, its answer is a failure that names `return`,
    never "not attempted"."""
    def forgot(*args):
        answer = EXERCISES[name].reference(*args)
        print(end="")
        answer = None
        return answer

    def printed(*args):
        print(EXERCISES[name].reference(*args), end="\r")

    for attempt in (forgot, printed):
        outcome = EXERCISES[name].run(attempt)
        assert outcome.status == FAILED and "did you forget `return`" in outcome.message, outcome.message


@pytest.fixture(autouse=True)
def fresh_hint_steps(monkeypatch):
    """Every test starts as a learner who has not failed yet (the hint steps count failures per process)."""
    monkeypatch.setattr(framework, "_PROGRESS", {})


@pytest.mark.parametrize("name, wrong", WRONG_CASES, ids=[f"{n}-{w.__name__}" for n, w in WRONG_CASES])
def test_a_plausible_wrong_answer_is_caught(name, wrong):
    exercise = EXERCISES[name]
    outcome = exercise.run(wrong)
    if outcome.status == RAISED:                   # a wrong answer that raises: the learner sees that exception
        assert wrong in RAISING, f"{wrong.__name__} raised {outcome.error!r}"
        with pytest.raises(type(outcome.error)):
            exercise.check(wrong, picture=False)
        return
    assert outcome.status == FAILED, f"{wrong.__name__} passed the grader of {name}"
    message = outcome.message
    assert message.startswith(f"{name}: case {outcome.cases} of {len(exercise.cases)} is wrong.")
    for part in ("input:", "expected:", "obtained:", "why:"):
        assert part in message
    assert len(message.splitlines()) < 60, "the failing input is shown compactly"
    with pytest.raises(ExerciseFailed, match=f"^{name}: case") as raised:
        exercise.check(wrong, picture=False)
    assert isinstance(raised.value, AssertionError)
    assert f"hint 1/{len(exercise.hints)}: {outcome.first_step or exercise.hints[0]}" in str(raised.value)


def test_a_failure_names_the_first_differing_pixel_and_draws_the_two_maps():
    exercise = EXERCISES["limits_distance_map"]
    outcome = exercise.run(lambda shape: np.full(shape, 2.0))
    first_shape = exercise.cases[0][0][0]
    assert outcome.cases == 1 and f"shape = {first_shape}" in outcome.message
    assert "the first at (0, 0): expected 0.5, obtained 2" in outcome.message
    args, expected = exercise.cases[0]
    figure = exercise.picture(args, expected, ldm_of_the_released_code(*args))
    assert [ax.get_title() for ax in figure.axes[:3]] == ["expected", "obtained", "|obtained - expected|"]
    assert exercise.picture(args, expected, "not a map") is None
    plt.close(figure)


def test_a_wrong_p_star_is_drawn_on_its_map():
    exercise = EXERCISES["nearest_candidate"]
    outcome = exercise.run(greedy_best_pixel)
    figure = exercise.picture(*outcome.failing)
    legend = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert legend == ["centroid", "expected p*", "obtained"]
    plt.close(figure)


def test_the_learner_cannot_change_the_graders_inputs():
    def scribbles(mask):
        mask[...] = True                               # an in-place change must not leak into later cases
        raise NotImplementedError
    exercise = EXERCISES["obstacle_distance_brute_force"]
    before = [args[0].copy() for args, _ in exercise.cases]
    exercise.run(scribbles)
    assert all(np.array_equal(b, args[0]) for b, (args, _) in zip(before, exercise.cases, strict=True))


# --------------------------------------------------------------------------- the learner's own exception
def test_the_learners_exception_is_raised_as_itself_at_the_learners_line_without_a_hint():
    def broken(shape):
        return np.zeros(shape) + undefined_name        # noqa: F821 (the learner's typo)
    exercise = EXERCISES["limits_distance_map"]
    outcome = exercise.run(broken)
    assert outcome.status == RAISED and isinstance(outcome.error, NameError)
    assert "raised NameError: name 'undefined_name' is not defined on case 1 of" in outcome.message
    first = outcome.error.__traceback__
    assert first.tb_frame.f_code is broken.__code__, "the traceback starts at the learner's function"
    with pytest.raises(NameError) as raised:
        check("limits_distance_map", broken, picture=False)
    note = "\n".join(raised.value.__notes__)
    assert "raised by your limits_distance_map on case 1 of 40" in note and "shape = (1, 1)" in note
    assert "hint" not in note and "expected" not in note, "nothing was compared: no hint assumes a wrong value"


def test_a_not_implemented_error_after_the_first_case_is_the_learners_exception():
    def half_done(shape):
        if shape[0] > 1:
            raise NotImplementedError("only 1 x 1 so far")
        return np.full(shape, 0.5)
    outcome = EXERCISES["limits_distance_map"].run(half_done)
    assert outcome.status == RAISED and outcome.cases == 2 and "only 1 x 1 so far" in outcome.message


# --------------------------------------------------------------------------- the time limit
def test_an_endless_loop_is_stopped_with_a_clear_message():
    def spins(shape):
        while True:
            pass
    threads = threading.active_count()
    start = time.perf_counter()
    outcome = EXERCISES["limits_distance_map"].run(spins, time_limit=0.3)
    assert time.perf_counter() - start < 3
    assert outcome.status == TIMED_OUT
    assert outcome.message.startswith("limits_distance_map: your function took longer than 0.3 s on case 1 of 40")
    time.sleep(0.2)
    assert threading.active_count() == threads, "the endless loop was stopped, not left running"
    with pytest.raises(ExerciseFailed, match=r"took longer than 0\.3 s on case 1") as raised:
        check("limits_distance_map", spins, time_limit=0.3)
    assert "hint" not in str(raised.value)


def test_a_slow_answer_fails_on_its_first_slow_case_not_after_all_of_them():
    def slow_on_big_images(shape):
        if shape[0] * shape[1] > 100:
            time.sleep(1.0)
        r, c = np.arange(shape[0]), np.arange(shape[1])
        return np.minimum(np.minimum(r + 0.5, shape[0] - 0.5 - r)[:, None], np.minimum(c + 0.5, shape[1] - 0.5 - c))
    exercise = EXERCISES["limits_distance_map"]
    first_big = next(k for k, ((shape,), _) in enumerate(exercise.cases) if shape[0] * shape[1] > 100)
    outcome = exercise.run(slow_on_big_images, time_limit=0.3)
    assert outcome.status == TIMED_OUT and outcome.cases == first_big + 1


def test_the_default_time_limit_leaves_room_for_every_solution():
    for name, exercise in EXERCISES.items():
        solution = load_function((SOLUTIONS / f"{name}.py").read_text(encoding="utf-8"), name)
        slowest = 0.0
        for args, _ in exercise.cases:
            start = time.perf_counter()
            solution(*args)
            slowest = max(slowest, time.perf_counter() - start)
        assert slowest < exercise.time_limit / 4, (name, slowest)      # room for a slower machine


# --------------------------------------------------------------------------- hints in steps
def test_hints_come_in_steps_the_formula_last():
    exercise = EXERCISES["wilson_interval"]
    formula = exercise.hints[-1]
    messages = []
    for _ in range(3):
        with pytest.raises(ExerciseFailed) as raised:
            check("wilson_interval", wald_interval, picture=False)
        messages.append(str(raised.value))
    assert "hint 1/3" in messages[0] and "hint 2/3" not in messages[0] and "hint('wilson_interval')" in messages[0]
    assert exercise.hints[1] in messages[1] and formula not in messages[1], "two failures: no formula yet"
    assert formula in messages[2]


def test_hint_on_request_shows_the_next_step_and_the_formula_only_with_all_steps(capsys):
    """The issue's defect: the second failure's hint gave the whole solution away. hint(name) shows one more step
    each time but never the formula; all_steps=True shows it."""
    exercise = EXERCISES["es_angle"]
    hint("es_angle")
    out = capsys.readouterr().out
    assert exercise.hints[0] in out and exercise.hints[1] not in out
    for _ in range(5):
        hint("es_angle")
    out = capsys.readouterr().out
    assert exercise.hints[1] in out and exercise.hints[-1] not in out
    assert "hint('es_angle', all_steps=True)" in out
    hint("es_angle", all_steps=True)
    assert exercise.hints[-1] in capsys.readouterr().out
    hint("decision_error", all_steps=True)
    out = capsys.readouterr().out
    assert all(h in out for h in EXERCISES["decision_error"].hints)


def test_every_exercise_has_at_least_three_hint_steps_the_formula_last():
    for name, exercise in EXERCISES.items():
        assert len(exercise.hints) >= framework.MIN_HINT_STEPS == 3 and all(exercise.hints), name
        assert len(set(exercise.hints)) == len(exercise.hints), name
    with pytest.raises(ValueError, match="at least 3"):
        dataclasses.replace(EXERCISES["es_angle"], hints=EXERCISES["es_angle"].hints[-2:])


# --------------------------------------------------------------------------- odd values are guarded
class Hostile:
    """A value whose comparison, conversion and display all raise."""

    def __eq__(self, other):
        raise RuntimeError("no comparing me")

    __hash__ = None

    def __repr__(self):
        raise RuntimeError("no showing me")

    def __float__(self):
        raise RuntimeError("no converting me")

    def __iter__(self):
        raise RuntimeError("no iterating me")

    def __array__(self, *args, **kwargs):
        raise RuntimeError("no array of me")


@pytest.mark.parametrize("name", list(EXERCISES))
@pytest.mark.parametrize("odd", [10 ** 400, Hostile(), [Hostile()], "a string", [[1, 2], [3]]],
                         ids=["huge-int", "hostile", "list-of-hostile", "string", "ragged"])
def test_an_odd_answer_fails_with_a_message_and_no_internal_error(name, odd):
    outcome = EXERCISES[name].run(lambda *args: odd)
    assert outcome.status == FAILED, outcome
    assert "why:" in outcome.message and "Traceback" not in outcome.message
    if isinstance(odd, Hostile):
        assert "cannot be shown" in outcome.message


def test_a_huge_int_says_it_could_not_compare():
    outcome = EXERCISES["limits_distance_map"].run(lambda shape: 10 ** 400)
    assert "could not compare: " in outcome.message and "OverflowError" in outcome.message
    assert "an int of 401 digits" in outcome.message


def test_bad_use_of_check_says_what_is_wrong():
    with pytest.raises(CheckUsageError, match="no exercise 'nope'"):
        check("nope", lambda: None)
    with pytest.raises(CheckUsageError, match="the function you wrote"):
        check("es_angle", 3.0)
    with pytest.raises(CheckUsageError, match="the exercise's name, a string such as 'es_angle'; got a list"):
        check(["x"], lambda: None)
    with pytest.raises(CheckUsageError, match="no exercise"):
        hint("nope")


# --------------------------------------------------------------------------- the statements' conventions
def soft_update_in_place(target_params, online_params, polyak):
    """Right numbers, but written into the given arrays (the statement asks for new ones)."""
    for t, o in zip(target_params, online_params, strict=True):
        t *= polyak
        t += (1 - polyak) * o
    return target_params


def soft_update_returns_views(target_params, online_params, polyak):
    """Right numbers when polyak = 1 only: hands back the target arrays themselves."""
    return [t if polyak == 1 else polyak * t + (1 - polyak) * o
            for t, o in zip(target_params, online_params, strict=True)]


def nearest_as_floats(esm, centroid, threshold):
    """The right pixel as floats: not usable as indices."""
    candidates = np.argwhere(esm > threshold)
    if len(candidates) == 0:
        return None
    row, col = candidates[np.argmin(((candidates - np.asarray(centroid)) ** 2).sum(1))]
    return float(row), float(col)


def window_as_floats(centroid, n, window_fraction):
    """The right bounds as floats: esm[row0:row1] would fail."""
    les_window = load_function((SOLUTIONS / "les_window.py").read_text(encoding="utf-8"), "les_window")
    return tuple(float(v) for v in les_window(centroid, n, window_fraction))


def singulated_as_int(boxes, distance):
    """1 / 0 instead of True / False."""
    is_singulated = load_function((SOLUTIONS / "is_singulated.py").read_text(encoding="utf-8"), "is_singulated")
    return int(is_singulated(boxes, distance))


def test_an_in_place_soft_update_fails_because_the_statement_asks_for_new_arrays():
    outcome = EXERCISES["soft_update"].run(soft_update_in_place)
    assert outcome.status == FAILED and "changed its argument target_params in place" in outcome.message
    outcome = EXERCISES["soft_update"].run(soft_update_returns_views)
    assert outcome.status == FAILED and "returned its argument target_params itself" in outcome.message
    assert "new arrays" in EXERCISES["soft_update"].statement and "unchanged" in EXERCISES["soft_update"].statement


@pytest.mark.parametrize("name, wrong, why", [("nearest_candidate", nearest_as_floats, "expected an int"),
                                              ("les_window", window_as_floats, "expected an int"),
                                              ("is_singulated", singulated_as_int, "expected True or False")])
def test_the_return_type_the_statement_names_is_enforced(name, wrong, why):
    outcome = EXERCISES[name].run(wrong)
    assert outcome.status == FAILED and why in outcome.message


def test_every_map_statement_states_the_one_pixel_convention():
    convention = "pixel (r, c) has its centre at (r, c)"
    for name in ("limits_distance_map", "nearest_candidate", "es_angle", "les_window"):
        assert convention in EXERCISES[name].statement, name
    assert "r + 0.5" not in " ".join(EXERCISES[n].statement for n in EXERCISES)


# --------------------------------------------------------------------------- what the learner sees
def test_the_maps_chapter_loads_no_torch():
    """Importing the graders and grading every exercise of notebook 02 (with its solution) in a fresh process."""
    maps = [name for name, exercise in EXERCISES.items() if exercise.notebook == "02_empty_space_map"]
    script = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        from singlib.exercises import check, EXERCISES
        for name in {maps!r}:
            namespace = {{}}
            exec(Path("notebooks/solutions", name + ".py").read_text(encoding="utf-8"), namespace)
            check(name, namespace[name])
        print("torch" in sys.modules)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(maps) == 5 and all(line.startswith("✓ ") for line in lines[:-1]) and len(lines) == 6
    assert lines[-1] == "False", "grading the map exercises imported torch"


LEARNER_SCRIPT = """
import numpy as np
from singlib.exercises import check

def limits_distance_map(shape):
    rows, cols = shape
    return np.zeros(shape) + {body}

check("limits_distance_map", limits_distance_map{extra})
"""


def run_learner_script(tmp_path, body, extra=""):
    path = tmp_path / "learner.py"
    path.write_text(LEARNER_SCRIPT.format(body=body, extra=extra), encoding="utf-8")
    return subprocess.run([sys.executable, str(path)], capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_a_plain_script_shows_a_wrong_answer_without_any_traceback(tmp_path):
    done = run_learner_script(tmp_path, "rows")
    assert done.returncode == 1
    assert done.stderr.startswith("ExerciseFailed: limits_distance_map: case 1 of 40 is wrong."), done.stderr
    assert "Traceback" not in done.stderr and "singlib" not in done.stderr.split("\n")[0][40:]


def test_a_plain_script_shows_the_learners_exception_at_the_learners_line_only(tmp_path):
    done = run_learner_script(tmp_path, "undefined_name")
    assert done.returncode == 1
    assert "NameError: name 'undefined_name' is not defined" in done.stderr
    assert 'learner.py", line 7, in limits_distance_map' in done.stderr
    assert "raised by your limits_distance_map on case 1 of 40" in done.stderr
    assert "exercises" not in done.stderr.replace("singlib.exercises", ""), done.stderr
    assert "framework.py" not in done.stderr


def test_a_plain_script_stops_an_endless_loop(tmp_path):
    done = run_learner_script(tmp_path, "[0 for _ in iter(int, 1)]", extra=", time_limit=0.5")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("ExerciseFailed: limits_distance_map: your function took longer than 0.5 s "
                                  "on case 1 of 40")


def test_in_an_ipython_kernel_the_learner_sees_no_grader_frame():
    import nbformat
    from nbclient import NotebookClient
    cells = ["import numpy as np\nfrom singlib.exercises import check",
             "def limits_distance_map(shape):\n    return np.zeros(shape)\n"
             "check('limits_distance_map', limits_distance_map, picture=False)",
             "def limits_distance_map(shape):\n    return np.zeros(shape) + undefined_name\n"
             "check('limits_distance_map', limits_distance_map)",
             "def limits_distance_map(shape):\n    while True:\n        pass\n"
             "check('limits_distance_map', limits_distance_map, time_limit=0.5)",
             "check(['x'], limits_distance_map)",
             "def limits_distance_map(shape):\n    raise SystemExit(3)\n"
             "check('limits_distance_map', limits_distance_map)",
             "print('the kernel is still alive')"]
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    NotebookClient(notebook, timeout=120, kernel_name="python3", allow_errors=True).execute()
    errors = [next((o for o in cell.outputs if o.output_type == "error"), None) for cell in notebook.cells]
    wrong, raised, endless, misuse, exits = errors[1:6]
    assert wrong.ename == "ExerciseFailed" and wrong.evalue.startswith("limits_distance_map: case 1 of 40")
    assert len(wrong.traceback) == 1, "the message alone, no frames"
    assert raised.ename == "NameError"
    shown = "\n".join(raised.traceback)
    assert "undefined_name" in shown and "raised by your limits_distance_map on case 1" in shown
    assert "framework.py" not in shown and "exercises" not in shown.replace("singlib.exercises import", "")
    assert endless.ename == "ExerciseFailed" and "took longer than 0.5 s on case 1" in endless.evalue
    assert misuse.ename == "CheckUsageError" and len(misuse.traceback) == 1
    assert exits.ename == "ExerciseFailed" and "your function raised SystemExit: 3 on case 1" in exits.evalue
    assert len(exits.traceback) == 1, "the learner's exit() is one message, not IPython's SystemExit notice"
    assert notebook.cells[-1].outputs[0].text == "the kernel is still alive\n"


# --------------------------------------------------------------------------- one policy for every exercise
def solution_of(name: str):
    return load_function((SOLUTIONS / f"{name}.py").read_text(encoding="utf-8"), name)


def as_float32(value):
    """The same answer in single precision: real numbers as np.float32 (arrays as float32 arrays); ints, bools and
    None as they are."""
    if value is None or isinstance(value, (bool, int, np.bool_, np.integer)):
        return value
    if isinstance(value, (tuple, list)):
        return type(value)(as_float32(v) for v in value)
    if isinstance(value, np.ndarray):
        return value.astype(np.float32) if value.dtype.kind == "f" else value
    return np.float32(value)


@pytest.mark.parametrize("name", list(EXERCISES))
def test_a_float32_answer_passes_every_exercise(name):
    """One tolerance for all: float32 passed two exercises and failed three with "the two directions differ by
    0.0 degrees" or "6 of 6 values differ" where expected and obtained printed identically."""
    exercise = EXERCISES[name]
    outcome = exercise.run(lambda *args: as_float32(exercise.reference(*args)))
    assert outcome.status == PASSED, outcome.message


def test_a_number_beyond_the_tolerance_never_prints_like_the_expected_one():
    exercise = EXERCISES["es_angle"]
    beyond = 3 * (ABSOLUTE_TOLERANCE + RELATIVE_TOLERANCE * math.pi)
    outcome = exercise.run(lambda *args: exercise.reference(*args) + beyond)
    assert outcome.status == FAILED and "0.0 degrees" not in outcome.message
    assert re.search(r"differ by [1-9][0-9.e-]* rad", outcome.message), outcome.message
    shaped = EXERCISES["shaped_reward"]
    outcome = shaped.run(lambda *args: shaped.reference(*args) * (1 + 3 * RELATIVE_TOLERANCE) - 3 * ABSOLUTE_TOLERANCE)
    obtained, expected = re.search(r"obtained (\S+), expected (\S+):", outcome.message).groups()
    assert obtained != expected and TOLERANCE in outcome.message
    assert two_numbers(0.1, 0.1 + 1e-12) == ("0.1", "0.100000000001")


def test_degrees_for_radians_are_named_and_the_hint_is_about_radians():
    """90 for pi/2 got a hint about the sign convention."""
    es_angle = solution_of("es_angle")
    with pytest.raises(ExerciseFailed) as raised:
        check("es_angle", lambda best_pixel, centroid: math.degrees(es_angle(best_pixel, centroid)), picture=False)
    message = str(raised.value)
    assert "degrees where the statement asks for radians?" in message
    assert f"hint 1/3: {DEGREES.hint}" in message and EXERCISES["es_angle"].hints[0] not in message
    outcome = EXERCISES["es_angle"].run(lambda best_pixel, centroid: math.degrees(es_angle(best_pixel, centroid)) % 360)
    assert outcome.first_step == DEGREES.hint, "270 for -pi/2 is degrees too"


@pytest.mark.parametrize("name, scale", [("wilson_interval", lambda v: (100 * v[0], 100 * v[1])),
                                         ("mcnemar_test", lambda v: (100 * v[0], v[1])),
                                         ("decision_error", lambda v: 100 * v)])
def test_a_percent_for_a_fraction_is_named(name, scale):
    solution = solution_of(name)
    outcome = EXERCISES[name].run(lambda *args: scale(solution(*args)))
    assert outcome.status == FAILED and "a percent where the statement asks for a fraction" in outcome.message
    assert outcome.first_step == PERCENT.hint


def spoil(argument) -> bool:
    """Change an argument in place the way a learner might (True when it could be changed)."""
    if isinstance(argument, np.ndarray) and argument.size:
        argument.flat[0] = not argument.flat[0] if argument.dtype == bool else argument.flat[0] + 1
        return True
    if isinstance(argument, list) and argument:
        if not spoil(argument[0]):
            argument.append(argument[0])
        return True
    return False


ARRAY_TAKING = [name for name, exercise in EXERCISES.items()
                if any(isinstance(a, (np.ndarray, list)) for a in exercise.cases[0][0])]


@pytest.mark.parametrize("name", ARRAY_TAKING)
def test_an_answer_that_changes_an_input_fails_in_every_exercise_that_takes_arrays(name):
    """Only soft_update checked its inputs: obstacle_distance_brute_force and critic_target accepted a changed one."""
    exercise = EXERCISES[name]

    def right_but_scribbles(*args):
        answer = exercise.reference(*copy.deepcopy(args))
        assert any(spoil(argument) for argument in args)
        return answer
    outcome = exercise.run(right_but_scribbles)
    assert outcome.status == FAILED and "in place; every exercise leaves its arguments as they were" in outcome.message
    assert outcome.first_step == framework.NEW_VALUES_STEP


def test_the_exercises_that_take_arrays_are_all_checked():
    assert {"obstacle_distance_brute_force", "nearest_candidate", "class_weights", "is_singulated", "critic_target",
            "soft_update", "mcnemar_test", "method_tests"} <= set(ARRAY_TAKING)


def in_container(value, container: str):
    """The same answer in another container (list, tuple, NumPy array, torch tensor); a number as a 0-d array or
    tensor, None as it is, a number in a list or tuple not at all (None: no such form)."""
    import torch
    if value is None:
        return value
    if isinstance(value, list):                          # a list of arrays
        return {"list": [v.tolist() for v in value], "tuple": tuple(value), "array": [np.asarray(v) for v in value],
                "tensor": [torch.as_tensor(v) for v in value]}[container]
    if np.ndim(value) == 0:
        return {"array": np.array(value), "tensor": torch.tensor(value)}.get(container)
    array = np.asarray(value)
    return {"list": array.tolist(), "tuple": tuple(array.tolist()), "array": array,
            "tensor": torch.as_tensor(array)}[container]


CONTAINED = [(name, container) for name, exercise in EXERCISES.items() for container in ("list", "tuple", "array",
                                                                                      "tensor")
             if isinstance(exercise.cases[0][1], (np.ndarray, tuple, list)) or container in ("array", "tensor")]
"""Every exercise with every container its answer can come in (a number: a 0-d array or tensor, not a list)."""


@pytest.mark.parametrize("name, container", CONTAINED)
def test_any_array_like_is_accepted_in_every_exercise(name, container):
    """One rule for return types: lists, arrays and tuples were accepted in some exercises and refused in others
    (a tuple of arrays in soft_update, a tensor wherever the answer is compared exactly)."""
    exercise = EXERCISES[name]

    def contained(*args):
        answer = exercise.reference(*args)
        converted = in_container(answer, container)
        return answer if converted is None else converted
    outcome = exercise.run(contained)
    assert outcome.status == PASSED, outcome.message


def test_every_statement_of_an_array_answer_says_that_any_array_like_is_accepted():
    for name, exercise in EXERCISES.items():
        expected = exercise.cases[0][1]
        if isinstance(expected, (np.ndarray, tuple, list)):
            assert "any array-like" in exercise.statement, name
        else:
            assert "one number" in exercise.statement or "a bool" in exercise.statement, name


@pytest.mark.parametrize("name, wrong, why", [
    ("limits_distance_map", ldm_of_the_released_code, "half a pixel off"),
    ("limits_distance_map", ldm_square_only, "a square map"),
    ("obstacle_distance_brute_force", odt_to_every_obstacle_pixel, "0 inside the obstacles"),
    ("obstacle_distance_brute_force", odt_city_block, "|drow| + |dcol|"),
    ("obstacle_distance_brute_force", odt_zero_without_obstacles, "+inf everywhere"),
    ("nearest_candidate", greedy_best_pixel, "the map's best pixel"),
    ("nearest_candidate", nearest_at_or_above, "strictly above"),
    ("nearest_candidate", nearest_last_of_ties, "a tie"),
    ("es_angle", angle_without_the_y_flip, "mirrored top to bottom"),
    ("es_angle", angle_toward_the_centroid, "the opposite direction"),
    ("les_window", window_closed_end, "one short"),
    ("les_window", window_not_cut, "outside [0, n]"),
    ("class_weights", weights_inverse_frequency, "1 / f_c"),
    ("class_weights", weights_not_normalised, "not the scale"),
    ("is_singulated", singulated_at_or_beyond, "equal is not farther"),
    ("shaped_reward", reward_sign_error, "aligned push costs more"),
    ("shaped_reward", reward_invalid_is_terminal, "invalid push"),
    ("shaped_reward", reward_without_the_half, "has a half"),
    ("critic_target", target_done_includes_truncated, "truncated"),
    ("critic_target", target_without_gamma, "not discounted"),
    ("soft_update", polyak_swapped, "swapped"),
    ("soft_update", polyak_hard_copy, "a copy of the online net"),
    ("wilson_interval", wald_interval, "Wald"),
    ("two_proportion_test", two_proportion_unpooled, "unpooled"),
    ("decision_error", error_sign_error, "1 - e"),
    ("detectable_difference", detectable_one_group, "one mean"),
    ("detectable_difference", detectable_one_sided, "one-sided"),
    ("detectable_difference", detectable_without_power, "50 % power"),
    ("mcnemar_test", mcnemar_over_every_scene, "all n scenes"),
    ("mcnemar_test", mcnemar_chi_square, "chi-square"),
    ("mcnemar_test", mcnemar_b_minus_a, "wrong way round"),
    ("method_tests", method_tests_scene_pairs_twice, "both values from the pooled"),
    ("method_tests", method_tests_student, "Student's"),
], ids=lambda v: getattr(v, "__name__", None))
def test_the_why_and_the_first_hint_follow_the_mistake_made(name, wrong, why):
    exercise = EXERCISES[name]
    outcome = exercise.run(wrong)
    assert outcome.status == FAILED and why in outcome.message.splitlines()[1], outcome.message
    mistake = next(m for m in exercise.mistakes if m.why == outcome.message.splitlines()[1][len("  why:      "):])
    assert outcome.first_step == mistake.hint != exercise.hints[0]
    with pytest.raises(ExerciseFailed, match=re.escape(f"hint 1/{len(exercise.hints)}: {mistake.hint}")):
        exercise.check(wrong, picture=False)


def test_different_mistakes_get_different_first_hints_and_an_unknown_one_the_exercises_nudge():
    exercise = EXERCISES["es_angle"]
    firsts = {exercise.run(wrong).first_step for wrong in (angle_without_the_y_flip, angle_toward_the_centroid,
                                                            lambda b, c: math.degrees(math.atan2(c[0] - b[0], 0.5)))}
    assert len(firsts) == 3
    assert exercise.run(lambda best_pixel, centroid: 0.25).first_step is None, "nothing known: the exercise's nudge"


def test_a_map_failure_leads_with_the_real_error_and_names_no_precision():
    """obstacle_distance_brute_force failures led with "float32 array" against "float64 array", which is no error."""
    outcome = EXERCISES["obstacle_distance_brute_force"].run(odt_city_block)
    lines = outcome.message.splitlines()
    assert lines[1].startswith("  why:      ") and "|drow| + |dcol|" in lines[1]
    assert "float32" not in outcome.message and "float64" not in outcome.message


REFERENCE_PATCH = """
import numpy as np
import singlib.heuristics
{before}
from singlib.exercises import EXERCISES, check
{after}
print(EXERCISES["limits_distance_map"].run(lambda shape: np.zeros(shape)).status)
print(EXERCISES["es_angle"].run(lambda best_pixel, centroid: 0.0).status)
"""


def run_patch(before: str = "", after: str = "") -> subprocess.CompletedProcess:
    script = REFERENCE_PATCH.format(before=before, after=after)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_the_references_are_bound_when_singlib_exercises_is_imported():
    """After singlib.heuristics.limits_distance_map = wrong, np.zeros passed all 40 cases (a lazy reference)."""
    patch = ("singlib.heuristics.limits_distance_map = lambda shape: np.zeros(shape)\n"
             "singlib.heuristics.image_angle = lambda start, end: 0.0")
    done = run_patch(after=patch)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [FAILED, FAILED]


def test_a_reference_replaced_before_the_import_is_refused_with_a_message():
    done = run_patch(before="singlib.heuristics.limits_distance_map = lambda shape: np.zeros(shape)")
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith("ReferenceReplaced: limits_distance_map: the grader cannot run: "
                                  "singlib.heuristics.limits_distance_map is not singlib's own function but <lambda> "
                                  "of __main__"), done.stderr


def test_every_reference_is_singlibs_own_function():
    for name, exercise in EXERCISES.items():
        assert exercise.library_functions, name
        for function in exercise.library_functions:
            assert function.replacement() is None, (name, function)
            assert function.module.startswith("singlib.") and not function.module.startswith("singlib.exercises")
    wrong = framework.LibraryFunction("singlib.heuristics", "limits_distance_map", np.zeros)
    assert wrong.replacement() == "zeros of numpy"


class SlowToRead:
    """An answer whose conversion takes seconds (its __array__ and __float__ sleep)."""

    def __array__(self, dtype=None, copy=None):
        time.sleep(3)
        return np.zeros(0)

    def __float__(self):
        time.sleep(3)
        return 0.0


@pytest.mark.parametrize("name", ["limits_distance_map", "es_angle"])
def test_reading_the_answer_runs_within_the_time_limit(name):
    """An answer whose __array__ slept blocked check for 15 s outside the time limit."""
    start = time.perf_counter()
    outcome = EXERCISES[name].run(lambda *args: SlowToRead(), time_limit=0.3)
    assert time.perf_counter() - start < 2
    assert outcome.status == TIMED_OUT and "reading your function's answer" in outcome.message


class StopsWhenRead:
    def __array__(self, dtype=None, copy=None):
        raise KeyboardInterrupt


@pytest.mark.parametrize("stop", [SystemExit(3), KeyboardInterrupt(), GeneratorExit()], ids=type)
def test_an_exception_that_would_stop_python_is_reported_as_the_learners(stop):
    """A KeyboardInterrupt or SystemExit of the learner's code escaped check bare."""
    def stops(shape):
        raise stop
    expected = f"your function raised {type(stop).__name__}.* on case 1 of 40: "
    with pytest.raises(ExerciseFailed, match=expected) as raised:
        check("limits_distance_map", stops, picture=False)
    assert raised.value.__cause__ is stop and "shape = (1, 1)" in str(raised.value)
    with pytest.raises(ExerciseFailed, match="raised KeyboardInterrupt"):
        check("limits_distance_map", lambda shape: StopsWhenRead(), picture=False)


def test_a_plain_script_reports_the_learners_exit_instead_of_exiting(tmp_path):
    done = run_learner_script(tmp_path, "__import__('sys').exit(3)")
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("ExerciseFailed: limits_distance_map: your function raised SystemExit: 3 on case 1 "
                                  "of 40: exit() and sys.exit() ask Python to stop"), done.stderr


def test_the_course_guide_states_the_grader_rules():
    text = (ROOT / "docs" / "course.md").read_text(encoding="utf-8")
    section = " ".join(text.split("## How the graders judge an answer", 1)[1].split("\n## ", 1)[0].split())
    for rule in (TOLERANCE, "float32", "any array-like", "an int", "a bool", "unchanged", "radians",
                 f"{framework.TIME_LIMIT:g} s", "converting and comparing", "all_steps=True",
                 f"at least {framework.MIN_HINT_STEPS} steps", "SystemExit", "singlib's own"):
        assert rule in section, rule


def test_the_notebooks_exercise_statements_follow_the_grader_rules():
    for path in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        for before, cell in itertools.pairwise(cells):
            name = next((t[len(TAG):] for t in cell.get("metadata", {}).get("tags", []) if t.startswith(TAG)), None)
            if name is None:
                continue
            statement = "".join(before["source"])
            assert before["cell_type"] == "markdown", name
            assert f'hint("{name}", all_steps=True)' in statement, name
            assert "float array" not in statement and "return a numpy array" not in statement.lower(), name
            if isinstance(EXERCISES[name].cases[0][1], (np.ndarray, tuple)):
                assert "any array-like" in statement, name
