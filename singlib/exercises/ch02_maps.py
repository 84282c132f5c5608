"""Notebook 02, the empty space map: LDM, ODT by brute force, p*, the ES angle, the LES window (no torch).

One pixel convention for all five (the library's, ``singlib.heuristics``): pixel (r, c) has its centre at (r, c),
the coordinates ``np.argwhere`` gives and the target centroid is measured in; the image's border lies half a pixel
outside the outermost centres, at -0.5 and rows - 0.5 (cols - 0.5).
"""

from __future__ import annotations

import math

import numpy as np

from .. import heuristics
from .compare import (compare_angles, compare_exact, compare_numbers, read_angle, read_array, same_direction,
                      within_tolerance)
from .framework import Exercise, bind
from .mistakes import DEGREES, Mistake
from .scenes import random_mask, scenes

PIXELS = ("pixel (r, c) has its centre at (r, c), the coordinates np.argwhere gives; the border lies at -0.5 and "
          "rows - 0.5 (cols - 0.5)")
"""The pixel convention every statement of this chapter states."""

# singlib's functions these graders compare with, bound when singlib.exercises is imported
LIMITS_DISTANCE_MAP = bind(heuristics, "limits_distance_map")
OBSTACLE_DISTANCE_MAP = bind(heuristics, "obstacle_distance_map")
NEAREST_CANDIDATE = bind(heuristics, "nearest_candidate")
IMAGE_ANGLE = bind(heuristics, "image_angle")
LOCAL_WINDOW = bind(heuristics, "local_window")


# --------------------------------------------------------------------------- pictures
def map_picture(args, expected, obtained):
    """Expected map, obtained map and their difference side by side (None if obtained is not such a map)."""
    import matplotlib.pyplot as plt  # matplotlib only when a picture is drawn
    got, problem = read_array(obtained)
    if problem or got.ndim != 2 or got.shape != np.shape(expected):
        return None
    expected = np.asarray(expected, float)
    with np.errstate(invalid="ignore"):                # inf - inf where both are +inf: no difference
        difference = np.where(got == expected, 0.0, np.abs(got - expected))
    finite = expected[np.isfinite(expected)]
    scale = (finite.min(), finite.max()) if finite.size else (None, None)   # one colour scale for both maps
    figure, axes = plt.subplots(1, 3, figsize=(9, 3))
    panels = (("expected", expected, "viridis", scale), ("obtained", got, "viridis", scale),
              ("|obtained - expected|", difference, "magma", (None, None)))
    for ax, (title, image, cmap, (low, high)) in zip(axes, panels, strict=True):
        drawn = ax.imshow(np.where(np.isfinite(image), image, np.nan), cmap=cmap, vmin=low, vmax=high)  # inf: blank
        figure.colorbar(drawn, ax=ax, fraction=0.046)
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
    figure.tight_layout()
    return figure


def candidate_picture(args, expected, obtained):
    """The map with its candidates, the centroid, the expected p* (star) and the obtained one (circle)."""
    import matplotlib.pyplot as plt  # matplotlib only when a picture is drawn
    esm, centroid, threshold = args
    figure, ax = plt.subplots(figsize=(4, 4))
    ax.imshow(esm, cmap="viridis")
    ax.contour(np.asarray(esm) > threshold, levels=[0.5], colors="white", linewidths=0.8)
    ax.plot(centroid[1], centroid[0], "x", color="red", ms=9, label="centroid")
    if expected is not None:
        ax.plot(expected[1], expected[0], "*", color="orange", ms=14, label="expected p*")
    try:
        row, col = (float(v) for v in obtained)
        ax.plot(col, row, "o", mfc="none", mec="magenta", ms=12, mew=2, label="obtained")
    except (TypeError, ValueError, OverflowError):
        pass                                       # None or not a pixel: nothing to mark
    ax.set_title(f"candidates: esm > {threshold} (white outline)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    figure.tight_layout()
    return figure


# --------------------------------------------------------------------------- cases
def _limits_cases():
    shapes = [(1, 1), (2, 2), (1, 5), (5, 1), (3, 4), (4, 3), (7, 7), (128, 128)]
    rng = np.random.default_rng(2)
    shapes += [tuple(int(s) for s in rng.integers(1, 41, 2)) for _ in range(32)]
    return [(shape,) for shape in shapes]


def _odt_cases():
    one_pixel = np.zeros((7, 7), bool)
    one_pixel[3, 3] = True
    wall = np.zeros((9, 12), bool)
    wall[:, :4] = True                                 # an obstacle along the left edge, thicker than 1 px
    masks = [wall, np.zeros((5, 5), bool), np.ones((6, 6), bool), one_pixel, np.ones((1, 1), bool),
             np.zeros((1, 1), bool), np.pad(np.ones((5, 5), bool), 3)]
    rng = np.random.default_rng(3)
    masks += [random_mask(rng, int(rng.integers(8, 49)), int(rng.integers(1, 5))) for _ in range(24)]
    return [(mask,) for mask in masks]


def _nearest_reference(esm, centroid, threshold):
    candidates = np.argwhere(np.asarray(esm) > threshold)
    if len(candidates) == 0:
        return None
    return NEAREST_CANDIDATE(candidates, centroid)[0]


def _nearest_cases():
    cases = []
    for V, _ in scenes():
        cases.append((heuristics.empty_space_map(V), heuristics.target_centroid(V), 0.9))
    V = scenes()[0][0]
    cases.append((heuristics.empty_space_map(V), heuristics.target_centroid(V), 0.5))
    wall = np.zeros((128, 128), np.float32)                 # the library's test: p* is not the map's maximum
    wall[:, :40] = 1
    wall[60:64, 44:48] = 0.5
    cases.append((heuristics.empty_space_map(wall), heuristics.target_centroid(wall), 0.9))
    tie = np.zeros((5, 5))
    tie[0, 2] = tie[4, 2] = tie[2, 0] = 1.0                 # three candidates 2 px from o: the first in row order
    cases.append((tie, (2.0, 2.0), 0.9))
    at_threshold = np.zeros((4, 4))
    at_threshold[0, 0], at_threshold[3, 3] = 0.5, 0.75      # 0.5 is not above a threshold of 0.5
    cases.append((at_threshold, (0.0, 1.0), 0.5))
    cases.append((np.zeros((6, 6)), (2.5, 2.5), 0.9))       # a flat map: no candidate
    rng = np.random.default_rng(4)
    for _ in range(20):
        n = int(rng.integers(3, 30))
        esm = rng.random((n, n)).round(2)                   # rounded: ties and values at the threshold happen
        cases.append((esm, tuple(float(v) for v in rng.uniform(0, n - 1, 2)), float(rng.choice([0.5, 0.8, 0.9]))))
    return cases


def _es_angle_reference(best_pixel, centroid):
    return IMAGE_ANGLE(centroid, best_pixel)


def _es_angle_cases():
    centre = (10.0, 10.0)
    cases = [((10, 14), centre), ((6, 10), centre), ((10, 6), centre), ((14, 10), centre),
             ((6, 14), centre), ((14, 6), centre), ((13, 14), (10.5, 9.25))]
    for V, _ in scenes():
        decision = heuristics.es_decision(V)
        if decision.best_pixel is not None and not decision.fallbacks:
            cases.append((decision.best_pixel, decision.centroid))
    rng = np.random.default_rng(5)
    for _ in range(20):
        best = tuple(int(v) for v in rng.integers(0, 128, 2))
        centroid = tuple(float(v) for v in rng.uniform(0, 127, 2))
        cases.append((best, centroid))
    return cases


def _les_window_cases():
    cases = [((63.5, 63.5), 128, 0.25), ((64.0, 64.0), 128, 0.25), ((1.0, 126.0), 128, 0.25),
             ((20.0, 20.0), 128, 0.05), ((0.0, 0.0), 128, 0.25), ((127.0, 127.0), 128, 1.0), ((5.5, 2.0), 16, 0.25)]
    for V, _ in scenes():
        cases.append((heuristics.target_centroid(V), 128, 0.25))
    rng = np.random.default_rng(6)
    for _ in range(24):
        n = int(rng.choice([16, 33, 64, 128]))
        centroid = tuple(float(v) for v in rng.uniform(0, n - 1, 2).round(int(rng.integers(0, 3))))
        cases.append((centroid, n, float(rng.choice([0.25, 0.1, 0.5, 1.0]))))
    return cases


# --------------------------------------------------------------------------- the mistakes they recognise
def _half_a_pixel_off(args, expected, obtained):
    """Every wrong distance off by exactly half a pixel: whole-pixel distances to the border."""
    got, _ = read_array(obtained)
    return got.shape == expected.shape and bool(np.all(within_tolerance(np.abs(got - expected), 0.5)
                                                       | within_tolerance(got, expected)))


def _square_map(args, expected, obtained):
    """A square map (the rows' or the columns' size for both) where the image is not square."""
    rows, cols = args[0]
    return rows != cols and read_array(obtained)[0].shape in ((rows, rows), (cols, cols))


def _zero_inside_obstacles(args, expected, obtained):
    """0 on obstacle pixels that are off the contour: the distance to every obstacle pixel."""
    got, _ = read_array(obtained)
    inside = np.asarray(args[0], bool) & (expected > 0)
    return bool(inside.any()) and bool(np.all(got[inside] == 0))


def _city_block(args, expected, obtained):
    """Whole numbers never shorter than the Euclidean distances, and longer somewhere: |drow| + |dcol|."""
    got, _ = read_array(obtained)
    finite = np.isfinite(expected)
    return bool(np.all(got[finite] == np.round(got[finite])) and np.all(got[finite] >= expected[finite] - 1e-6))


def _finite_without_obstacles(args, expected, obtained):
    got, _ = read_array(obtained)
    return bool(np.all(np.isinf(expected))) and not bool(np.all(np.isposinf(got)))


def _pixel(obtained):
    """The obtained p* as a (row, col) tuple of ints, or None."""
    row, col = (int(v) for v in obtained)
    return row, col


def _map_maximum(args, expected, obtained):
    esm = np.asarray(args[0])
    return _pixel(obtained) == tuple(int(v) for v in np.unravel_index(np.argmax(esm), esm.shape))


def _at_the_threshold(args, expected, obtained):
    esm, _, threshold = args
    return bool(np.asarray(esm)[_pixel(obtained)] == threshold)


def _a_later_tie(args, expected, obtained):
    esm, centroid, threshold = args
    row, col = _pixel(obtained)

    def squared(pixel):
        return (pixel[0] - centroid[0]) ** 2 + (pixel[1] - centroid[1]) ** 2
    return expected is not None and np.asarray(esm)[row, col] > threshold and squared((row, col)) == squared(expected)


def _angle_mistake(turn):
    """looks_like of an angle that is ``turn(expected)`` (and not the expected one itself)."""
    def looks_like(args, expected, obtained):
        got = read_angle(obtained)
        return got is not None and same_direction(got, turn(expected)) and not same_direction(got, expected)
    return looks_like


def _degrees_of_the_angle(args, expected, obtained):
    """The direction in degrees, in any representative (270 for -pi/2)."""
    got = read_angle(obtained)
    return got is not None and same_direction(math.radians(got), expected) and not same_direction(expected, 0.0)


def _window_end_one_short(args, expected, obtained):
    got = tuple(int(v) for v in obtained)
    return (got[0], got[2]) == (expected[0], expected[2]) and all(
        g in (e, e - 1) for g, e in ((got[1], expected[1]), (got[3], expected[3])))


def _window_not_cut(args, expected, obtained):
    n = args[1]
    return any(int(v) < 0 or int(v) > n for v in obtained)


# --------------------------------------------------------------------------- the exercises
EXERCISES = [
    Exercise(
        "limits_distance_map", "02_empty_space_map",
        f"LDM(r, c): the distance (pixels) from the centre of pixel (r, c) to the nearest border of a (rows, cols) "
        f"image, as an array of shape (rows, cols) (any array-like); {PIXELS}.",
        ("shape",), LIMITS_DISTANCE_MAP, _limits_cases, compare_numbers,
        ("LDM(r, c) is the smaller of two distances: from the centre of row r to the top or the bottom border, and "
         "from the centre of column c to the left or the right border; rows and columns may differ in number.",
         "pixel r's centre is at r and the borders at -0.5 and rows - 0.5, so along the rows the distance is "
         "min(r + 0.5, rows - 0.5 - r): the outermost pixels are half a pixel from the border, not 0 or 1.",
         "with r = np.arange(rows), c = np.arange(cols): np.minimum(np.minimum(r + 0.5, rows - 0.5 - r)[:, None], "
         "np.minimum(c + 0.5, cols - 0.5 - c)[None, :])."),
        map_picture,
        mistakes=(
            Mistake("some distances are exactly half a pixel off: the outermost pixel centres are half a pixel from "
                    "the border, not 0 or 1 pixel",
                    "pixel r's centre is at r and the top border at -0.5: the top row is 0.5 from it, and the bottom "
                    "row (rows - 1) is 0.5 from the bottom border at rows - 0.5.",
                    looks_like=_half_a_pixel_off),
            Mistake("a square map where the image is not square: rows and columns may differ in number",
                    "take rows, cols = shape apart: the distance along the rows uses rows, the one along the columns "
                    "cols; combine them with np.minimum and broadcasting ([:, None], [None, :]).",
                    looks_like=_square_map))),
    Exercise(
        "obstacle_distance_brute_force", "02_empty_space_map",
        "ODT by brute force: for every pixel, the Euclidean distance (pixels, between pixel centres) to the "
        "nearest pixel of the obstacles' contour C = contour_image(mask), as an array of the mask's shape (any "
        "array-like); +inf everywhere when there is no obstacle.",
        ("mask",), OBSTACLE_DISTANCE_MAP, _odt_cases, compare_numbers,
        ("C is the boundary of the obstacles, not every obstacle pixel: the ODT is 0 only on C and grows again "
         "inside an obstacle; with no obstacle C is empty.",
         "for every pixel, the smallest Euclidean distance sqrt(drow^2 + dcol^2) from its centre to the centre of a "
         "pixel of C; a minimum over an empty C is +inf.",
         "with P = np.argwhere(np.ones(shape)) and K = np.argwhere(C): ODT = sqrt(min over K of |P - K|^2), one "
         "row of P at a time or in chunks; a minimum over an empty C is +inf."),
        map_picture, time_limit=10.0,
        mistakes=(
            Mistake("0 inside the obstacles, where the distance to the contour C grows again: the distance to every "
                    "obstacle pixel rather than to C?",
                    "C = contour_image(mask) is the obstacles' boundary only: measure to np.argwhere(C), not to "
                    "np.argwhere(mask).",
                    looks_like=_zero_inside_obstacles),
            Mistake("without an obstacle the map must be +inf everywhere: C is empty, and a minimum over nothing is "
                    "+inf",
                    "when np.argwhere(C) has no row, return np.full(mask.shape, np.inf) before taking any minimum.",
                    looks_like=_finite_without_obstacles),
            Mistake("whole numbers, longer than the true distances: |drow| + |dcol| rather than the Euclidean "
                    "distance?",
                    "the distance between pixel centres (r1, c1) and (r2, c2) is sqrt((r1 - r2)^2 + (c1 - c2)^2).",
                    looks_like=_city_block))),
    Exercise(
        "nearest_candidate", "02_empty_space_map",
        f"p*: among the pixels with esm > threshold, the (row, col) nearest the centroid (row, col), as two ints "
        f"(a tuple, or any array-like of two ints); ties go to the first in row-major order; None when no pixel "
        f"is above the threshold; {PIXELS}.",
        ("esm", "centroid", "threshold"), _nearest_reference, _nearest_cases, compare_exact,
        ("the nearest of the good pixels, not the best one (the paper's point); strictly above the threshold; "
         "return plain ints (int(...)), usable as indices.",
         "list the candidates (the pixels with esm > threshold) as (row, col) in row-major order, measure each "
         "one's distance to the centroid and keep the first of the nearest; None when there is none.",
         "candidates = np.argwhere(esm > threshold); the squared distances ((candidates - centroid) ** 2).sum(1); "
         "np.argmin keeps the first of equal values, which is row-major order."),
        candidate_picture, library=(NEAREST_CANDIDATE,),
        mistakes=(
            Mistake("that is the map's best pixel; p* is the candidate nearest the centroid, not the best one",
                    "rank the candidates by their distance to the centroid, not by their esm value: the paper's "
                    "point is the nearest good pixel.",
                    looks_like=_map_maximum),
            Mistake("esm at that pixel equals the threshold: the candidates are the pixels strictly above it",
                    "use esm > threshold, not >=: a pixel exactly at the threshold is no candidate.",
                    looks_like=_at_the_threshold),
            Mistake("that pixel is as near the centroid as p*, a tie: ties go to the first candidate in row-major "
                    "order",
                    "np.argwhere lists the candidates in row-major order and np.argmin keeps the first of equal "
                    "distances: do not reverse or re-sort them.",
                    looks_like=_a_later_tie))),
    Exercise(
        "es_angle", "02_empty_space_map",
        f"theta (rad, one number, world frame, from +x toward +y) of the push from the target centroid toward p*, "
        f"both (row, col) in pixels; rows grow with -y; any angle equal to it modulo 2 pi is accepted; {PIXELS}.",
        ("best_pixel", "centroid"), _es_angle_reference, _es_angle_cases, compare_angles,
        ("the push goes from the centroid to p*, and a step down the image (a larger row) is a step toward -y.",
         "take the image step (drow, dcol) = p* - centroid; in the world it is (dx, dy) = (dcol, -drow): a larger "
         "column is +x, a larger row -y.",
         "the image step (drow, dcol) is the world direction (dx, dy) = (dcol, -drow): theta = atan2(-drow, "
         "dcol)."),
        library=(IMAGE_ANGLE,),
        mistakes=(
            Mistake(DEGREES.why, DEGREES.hint, looks_like=_degrees_of_the_angle),
            Mistake("the direction mirrored top to bottom (its y has the wrong sign): image rows grow with -y",
                    "a step to a larger row is a step toward -y: the world step of the image step (drow, dcol) is "
                    "(dcol, -drow), not (dcol, drow).",
                    looks_like=_angle_mistake(lambda theta: -theta)),
            Mistake("the opposite direction: the push goes from the centroid toward p*, not from p* to the centroid",
                    "the image step is p* minus the centroid: (best_pixel[0] - centroid[0], best_pixel[1] - "
                    "centroid[1]).",
                    looks_like=_angle_mistake(lambda theta: theta + math.pi)),
            Mistake("x and y swapped: math.atan2 takes y first, then x",
                    "theta = math.atan2(dy, dx), the world y first: math.atan2(-drow, dcol).",
                    looks_like=_angle_mistake(lambda theta: math.pi / 2 - theta)))),
    Exercise(
        "les_window", "02_empty_space_map",
        f"The LES window: half-open bounds (row0, row1, col0, col1), four ints (a tuple, or any array-like of four "
        f"ints), of the pixels whose centres lie in the closed square of side n * sqrt(window_fraction) centred on "
        f"the centroid (row, col), cut at the border of the n x n image, so that esm[row0:row1, col0:col1] is the "
        f"window; {PIXELS}.",
        ("centroid", "n", "window_fraction"), LOCAL_WINDOW, _les_window_cases, compare_exact,
        ("a pixel is inside when its centre is at most half the side from the centroid along both axes (a centre "
         "exactly on the square's edge counts); the bounds are ints, the end one past the last pixel, cut to "
         "[0, n].",
         "along each axis, with half = n sqrt(window_fraction) / 2, the pixels inside are those whose index i has "
         "centre - half <= i <= centre + half: round the two limits inward (up, then down).",
         "with half = n sqrt(f) / 2: the first index is ceil(centre - half), the last floor(centre + half), the "
         "half-open end the last + 1, each cut to [0, n]."),
        mistakes=(
            Mistake("a bound outside [0, n]: the window is cut at the image border",
                    "cut every bound to [0, n] (max(..., 0), min(..., n)): the window never leaves the image.",
                    looks_like=_window_not_cut),
            Mistake("an end bound one short: the bounds are half-open, the end is one past the last pixel inside",
                    "esm[row0:row1] stops before row1: row1 is the last row inside + 1, and col1 the last column "
                    "inside + 1.",
                    looks_like=_window_end_one_short))),
]
