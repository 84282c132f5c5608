"""Tests of the empty-space heuristics ES and LES (singlib.heuristics; the paper's section IV-A)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from singlib.actions import action_to_push, push_to_action
from singlib.config import SingulationConfig
from singlib.heuristics import (
    AT_BEST_PIXEL,
    EMPTY_WINDOW,
    FLAT_MAP,
    NO_OBSTACLES,
    contour_image,
    decide,
    decide_both,
    empty_space_map,
    es_action,
    es_decision,
    les_action,
    les_decision,
    limits_distance_map,
    local_window,
    obstacle_contour,
    obstacle_distance_map,
    obstacle_mask,
    target_centroid,
)
from singlib.observation import pixel_to_world

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- oracles, written from the paper
def boundary_oracle(mask: np.ndarray) -> np.ndarray:
    """Obstacle pixels with a 4-neighbour that is free or outside the image."""
    padded = np.pad(mask, 1)
    interior = (padded[1:-1, 1:-1] & padded[:-2, 1:-1] & padded[2:, 1:-1]
                & padded[1:-1, :-2] & padded[1:-1, 2:])
    return mask & ~interior


def odt_oracle(mask: np.ndarray) -> np.ndarray:
    """ODT(i, j) = min over contour points c of |[i, j] - c|, by brute force (chunked broadcasting)."""
    contour = np.argwhere(boundary_oracle(mask)).astype(float)
    pixels = np.argwhere(np.ones(mask.shape, bool)).astype(float)
    if len(contour) == 0:
        return np.full(mask.shape, np.inf)
    out = np.empty(len(pixels))
    for start in range(0, len(pixels), 512):
        chunk = pixels[start:start + 512]
        out[start:start + 512] = np.sqrt(((chunk[:, None, :] - contour[None, :, :]) ** 2).sum(-1)).min(1)
    return out.reshape(mask.shape)


def ldm_oracle(n_rows: int, n_cols: int) -> np.ndarray:
    """Distance of each pixel centre to the nearest of the four borders."""
    r, c = np.mgrid[0:n_rows, 0:n_cols] + 0.5
    return np.minimum.reduce([r, n_rows - r, c, n_cols - c])


def esm_oracle(V: np.ndarray) -> np.ndarray:
    mask = V == 1
    esm = np.minimum(odt_oracle(mask), ldm_oracle(*V.shape))
    esm[mask] = esm.min()
    if esm.max() == esm.min():
        return np.zeros_like(esm)
    return (esm - esm.min()) / (esm.max() - esm.min())


def angle_difference(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


# --------------------------------------------------------------------------- scene strategies
@st.composite
def masks(draw, min_side=1, max_side=40, square=False):
    rows = draw(st.integers(min_side, max_side))
    cols = rows if square else draw(st.integers(min_side, max_side))
    kind = draw(st.sampled_from(["noise", "rectangles"]))
    if kind == "noise":
        p = draw(st.floats(0, 1))
        seed = draw(st.integers(0, 2 ** 32 - 1))
        return np.random.default_rng(seed).random((rows, cols)) < p
    mask = np.zeros((rows, cols), bool)
    for _ in range(draw(st.integers(0, 6))):
        r0, c0 = draw(st.integers(-3, rows)), draw(st.integers(-3, cols))
        mask[max(r0, 0):max(r0 + draw(st.integers(1, 15)), 0), max(c0, 0):max(c0 + draw(st.integers(1, 15)), 0)] = True
    return mask


@st.composite
def scenes(draw, sides=st.one_of(st.integers(16, 64), st.just(128))):
    """A visual state: random obstacle rectangles (some partly outside), then a target rectangle on top."""
    n = draw(sides)
    V = np.zeros((n, n), np.float32)
    for _ in range(draw(st.integers(0, 13))):
        r0, c0 = draw(st.integers(-4, n - 1)), draw(st.integers(-4, n - 1))
        h, w = draw(st.integers(1, max(n // 4, 2))), draw(st.integers(1, max(n // 4, 2)))
        V[max(r0, 0):r0 + h, max(c0, 0):c0 + w] = 1.0
    r0, c0 = draw(st.integers(-2, n - 1)), draw(st.integers(-2, n - 1))
    h, w = draw(st.integers(1, 8)), draw(st.integers(1, 8))
    V[max(r0, 0):max(r0 + h, 1), max(c0, 0):max(c0 + w, 1)] = 0.5
    return V


def config_for(n: int) -> SingulationConfig:
    return SingulationConfig(image_size=n)


# --------------------------------------------------------------------------- the map, stage by stage
@SETTINGS
@given(masks())
def test_contour_is_every_boundary_pixel(mask):
    expected = boundary_oracle(mask)
    assert np.array_equal(contour_image(mask), expected)
    points = obstacle_contour(mask)
    assert points.shape == (int(expected.sum()), 2)
    assert np.array_equal(points, np.argwhere(expected))


@SETTINGS
@given(masks(max_side=48))
def test_odt_equals_brute_force_formula(mask):
    odt = obstacle_distance_map(mask)
    assert odt.dtype == np.float32 and odt.shape == mask.shape
    expected = odt_oracle(mask)
    if not mask.any():
        assert np.all(np.isinf(odt))
        return
    np.testing.assert_allclose(odt, expected, atol=1e-3, rtol=0)
    assert np.all(odt >= 0)
    assert np.all(odt[contour_image(mask)] == 0)
    assert np.all(odt[~contour_image(mask)] >= 1)


def test_odt_of_a_single_pixel():
    mask = np.zeros((5, 7), bool)
    mask[1, 2] = True
    r, c = np.mgrid[0:5, 0:7]
    np.testing.assert_allclose(obstacle_distance_map(mask), np.hypot(r - 1, c - 2), atol=1e-5)


@pytest.mark.parametrize("shape", [(1, 1), (2, 2), (5, 5), (4, 7), (128, 128)])
def test_ldm_is_symmetric_distance_to_border(shape):
    ldm = limits_distance_map(shape)
    assert ldm.dtype == np.float32 and ldm.shape == shape
    np.testing.assert_allclose(ldm, ldm_oracle(*shape), atol=0)
    assert np.array_equal(ldm, ldm[::-1]) and np.array_equal(ldm, ldm[:, ::-1])
    if shape[0] == shape[1]:
        assert np.array_equal(ldm, ldm.T)
    assert ldm.min() == 0.5


def test_ldm_values_at_128():
    ldm = limits_distance_map((128, 128))
    assert ldm[0, 0] == 0.5 and ldm[0, 64] == 0.5 and ldm[63, 63] == 63.5 and ldm[64, 64] == 63.5
    ldm[0, 0] = -1                                   # a copy: the cached map is not changed
    assert limits_distance_map((128, 128))[0, 0] == 0.5


@SETTINGS
@given(scenes(sides=st.integers(16, 48)))
def test_esm_equals_the_paper_formula(V):
    esm = empty_space_map(V)
    assert esm.dtype == np.float32 and esm.shape == V.shape
    assert esm.min() >= 0 and esm.max() <= 1
    np.testing.assert_allclose(esm, esm_oracle(V), atol=1e-5)
    if (V == 1).any():
        assert np.all(esm[V == 1] == 0)
    assert esm.max() == 1                            # the target's pixels are free, so the map is never flat


def test_obstacle_mask_excludes_target():
    V = np.array([[0, 0.5], [1, 1]], np.float32)
    assert np.array_equal(obstacle_mask(V), [[False, False], [True, True]])


def test_esm_without_obstacles_is_the_normalised_ldm():
    V = np.zeros((128, 128), np.float32)
    V[10:13, 20:25] = 0.5
    ldm = limits_distance_map(V.shape)
    np.testing.assert_allclose(empty_space_map(V), (ldm - ldm.min()) / (ldm.max() - ldm.min()), atol=1e-6)
    assert np.all(np.isinf(obstacle_distance_map(V == 1)))


def test_esm_all_obstacle_is_zero():
    assert np.array_equal(empty_space_map(np.ones((20, 20))), np.zeros((20, 20)))


def test_target_centroid():
    V = np.zeros((10, 10))
    V[2:4, 5:8] = 0.5
    assert target_centroid(V) == (2.5, 6.0)


# --------------------------------------------------------------------------- rotation invariance
def _unique_nearest(decision) -> bool:
    if decision.best_pixel is None or AT_BEST_PIXEL in decision.fallbacks:
        return True                                  # theta is then toward the centre, which rotates too
    distance = np.hypot(*(decision.candidates - np.asarray(decision.centroid)).T)
    distance.sort()
    return len(distance) == 1 or distance[1] - distance[0] > 1e-6


@SETTINGS
@given(scenes(), st.booleans())
def test_rotating_v_by_90_degrees_rotates_the_decision(V, local):
    n = V.shape[0]
    config = config_for(n)
    before = decide(V, local=local, config=config)
    after = decide(np.rot90(V), local=local, config=config)
    # np.rot90 (k=1) sends pixel (r, c) to (n - 1 - c, r): counter-clockwise in the image,
    # +90 degrees in the world because rows grow with -y.
    assert np.array_equal(after.esm, np.rot90(before.esm))
    r, c = before.centroid
    np.testing.assert_allclose(after.centroid, (n - 1 - c, r), atol=1e-9)
    if local:
        r0, r1, c0, c1 = before.window
        assert after.window == (n - c1, n - c0, r0, r1)
        assert np.array_equal(after.local_map, np.rot90(before.local_map))
    rotated = {(n - 1 - col, row) for row, col in before.candidates.tolist()}
    assert rotated == {tuple(p) for p in after.candidates.tolist()}
    assert after.fallbacks == before.fallbacks
    assert after.distance_px == pytest.approx(before.distance_px, abs=1e-9)
    assert after.distance == pytest.approx(before.distance, abs=1e-12)
    at_centre = np.allclose(before.centroid, (n - 1) / 2)
    if _unique_nearest(before) and not at_centre:
        assert angle_difference(after.theta, before.theta + math.pi / 2) < 1e-9
        assert after.best_pixel == (None if before.best_pixel is None
                                    else (n - 1 - before.best_pixel[1], before.best_pixel[0]))


def test_rotation_direction_on_a_known_scene():
    """A wall on the left: push toward +x. Rotated by np.rot90 the wall is at the bottom: push toward +y."""
    V = np.zeros((128, 128), np.float32)
    V[:, :64] = 1
    V[62:67, 70:73] = 0.5
    assert angle_difference(es_decision(V).theta, 0) < 1e-9
    assert angle_difference(es_decision(np.rot90(V)).theta, math.pi / 2) < 1e-9


# --------------------------------------------------------------------------- properties of every decision
def _check_decision(decision, V, config):
    n = V.shape[0]
    assert decision.action.dtype == np.float32 and decision.action.shape == (2,)
    assert np.all(np.isfinite(decision.action)) and np.all(np.abs(decision.action) <= 1)
    assert math.isfinite(decision.theta) and -math.pi <= decision.theta <= math.pi
    low, high = config.push_distance_range
    assert low <= decision.distance <= high
    np.testing.assert_allclose(decision.action, push_to_action(decision.theta, decision.distance, config))
    theta, d = action_to_push(decision.action, config)
    assert angle_difference(theta, decision.theta) < 1e-5 and d == pytest.approx(decision.distance, abs=1e-6)
    assert decision.candidates.ndim == 2 and decision.candidates.shape[1] == 2
    if decision.best_pixel is not None:
        assert tuple(decision.best_pixel) in {tuple(p) for p in decision.candidates.tolist()}
        values = decision.map[tuple(decision.candidates.T)]
        assert np.all(values > 0)
    if decision.local:
        r0, r1, c0, c1 = decision.window
        assert 0 <= r0 < r1 <= n and 0 <= c0 < c1 <= n
        if EMPTY_WINDOW not in decision.fallbacks:
            inside = decision.candidates
            assert np.all((inside[:, 0] >= r0) & (inside[:, 0] < r1) & (inside[:, 1] >= c0) & (inside[:, 1] < c1))
    if not decision.fallbacks or decision.fallbacks == (NO_OBSTACLES,):
        # theta is the world direction o -> p*: check the y flip through the observation module.
        o = pixel_to_world(decision.centroid, config)
        p = pixel_to_world(decision.best_pixel, config)
        assert angle_difference(math.atan2(p[1] - o[1], p[0] - o[0]), decision.theta) < 1e-9
        assert decision.distance == pytest.approx(min(max(np.hypot(*(p - o)), low), high))


@SETTINGS
@given(scenes(), st.booleans())
def test_every_decision_is_finite_and_consistent(V, local):
    config = config_for(V.shape[0])
    decision = decide(V, local=local, config=config)
    _check_decision(decision, V, config)
    action = les_action(V, config) if local else es_action(V, config)
    assert np.array_equal(action, decision.action)


@given(scenes())
def test_decide_both_equals_the_two_separate_decisions(V):
    """Sharing the map changes nothing: the same actions, angles, candidates and fallbacks."""
    config = config_for(V.shape[0])
    for shared, local in zip(decide_both(V, config), (False, True), strict=True):
        alone = decide(V, local=local, config=config)
        assert shared.local == local
        assert np.array_equal(shared.action, alone.action)
        assert shared.theta == alone.theta and shared.distance == alone.distance
        assert np.array_equal(shared.candidates, alone.candidates)
        assert np.array_equal(shared.esm, alone.esm)
        assert shared.fallbacks == alone.fallbacks


def test_decide_both_rejects_bad_input_like_decide():
    with pytest.raises(ValueError, match="threshold"):
        decide_both(np.full((128, 128), 0.5, np.float32), threshold=1.5)


def test_nearest_candidate_not_the_best_value():
    """p* is the nearest pixel above the threshold, not the map's maximum."""
    V = np.zeros((128, 128), np.float32)
    V[:, :40] = 1
    V[60:64, 44:48] = 0.5
    d = es_decision(V)
    values = d.esm[tuple(d.candidates.T)]
    assert d.esm[d.best_pixel] < values.max()
    assert d.distance_px == pytest.approx(np.hypot(*(d.candidates - np.asarray(d.centroid)).T).min())


# --------------------------------------------------------------------------- direction sanity
def test_wall_on_the_left_pushes_toward_plus_x():
    V = np.zeros((128, 128), np.float32)
    V[:, :64] = 1
    V[62:67, 70:73] = 0.5
    for decision in (es_decision(V), les_decision(V)):
        assert decision.fallbacks == ()
        assert abs(decision.theta) < 1e-9
        assert decision.action[0] == pytest.approx(0, abs=1e-7)


def test_wall_at_the_top_pushes_toward_minus_y():
    V = np.zeros((128, 128), np.float32)
    V[:64, :] = 1                                    # small rows are +y: the top of the table
    V[70:73, 62:67] = 0.5
    for decision in (es_decision(V), les_decision(V)):
        assert decision.fallbacks == ()
        assert decision.theta == pytest.approx(-math.pi / 2, abs=1e-9)
        assert decision.action[0] == pytest.approx(-0.5, abs=1e-7)


def test_distance_is_clipped_to_the_action_range():
    V = np.zeros((128, 128), np.float32)
    V[:, :64] = 1
    V[62:67, 70:73] = 0.5
    d = es_decision(V)
    assert d.distance_px * SingulationConfig().pixel_size == pytest.approx(d.distance)  # 21 px = 0.082 m
    V2 = np.zeros((128, 128), np.float32)
    V2[:, :10] = 1
    V2[5:8, 12:15] = 0.5                             # far from the empty region: clipped to 0.10 m
    d2 = es_decision(V2)
    assert d2.distance_px * SingulationConfig().pixel_size > 0.10 and d2.distance == 0.10
    assert d2.action[1] == pytest.approx(1)


def test_les_threshold_is_relative_to_the_window_maximum():
    """Near the target nothing beats 0.9 of the global max, yet LES finds candidates in its window."""
    V = np.zeros((128, 128), np.float32)
    V[:, 50:53] = 1                                  # a wall; the big empty region is on the right
    V[18:23, 18:23] = 0.5
    esm = empty_space_map(V)
    r0, r1, c0, c1 = local_window(target_centroid(V), 128)
    assert (r0, r1, c0, c1) == (0, 53, 0, 53)
    assert not (esm[r0:r1, c0:c1] > 0.9).any()
    les = les_decision(V)
    assert les.fallbacks == () and len(les.candidates) > 0
    assert np.all(les.candidates < 53)
    es = es_decision(V)
    assert es.best_pixel[1] > 53                     # ES crosses the wall, LES stays on its side
    assert les.best_pixel != es.best_pixel


def test_les_threshold_and_window_parameters():
    V = np.zeros((128, 128), np.float32)
    V[:, 50:53] = 1
    V[18:23, 18:23] = 0.5
    narrow = les_decision(V, threshold=0.99)
    wide = les_decision(V, threshold=0.5)
    assert len(narrow.candidates) < len(wide.candidates)
    small = les_decision(V, window_fraction=0.05)
    r0, r1, c0, c1 = small.window
    assert r1 - r0 == c1 - c0 == 29                  # 128 * sqrt(0.05) = 28.6 px, centred on (20, 20)


def test_window_size_and_clipping():
    assert local_window((63.5, 63.5), 128) == (32, 96, 32, 96)          # 64 px a side
    assert local_window((64.0, 64.0), 128) == (32, 97, 32, 97)          # 65 px: both ends on a centre
    assert local_window((1.0, 126.0), 128) == (0, 34, 94, 128)          # cut at the border


# --------------------------------------------------------------------------- degenerate scenes and fallbacks
def test_no_obstacles_pushes_toward_the_centre_region():
    V = np.zeros((128, 128), np.float32)
    V[20:25, 103:108] = 0.5                          # top right, o = (22, 105)
    for decision in (es_decision(V), les_decision(V)):
        assert decision.fallbacks == (NO_OBSTACLES,)
        assert -math.pi < decision.theta < -math.pi / 2                     # toward -x and -y
        _check_decision(decision, V, SingulationConfig())
    es = es_decision(V)
    assert np.array_equal(np.unique(es.candidates), np.arange(57, 71))     # the central 14 x 14 pixels
    assert es.best_pixel == (57, 70)                                        # their corner nearest o
    assert es.theta == pytest.approx(-3 * math.pi / 4)


def test_no_obstacles_target_at_the_centre():
    V = np.zeros((128, 128), np.float32)
    V[63:65, 63:65] = 0.5                            # o = (63.5, 63.5) is the image centre
    for decision in (es_decision(V), les_decision(V)):
        assert np.all(np.isfinite(decision.action))
        assert decision.distance == 0.02


def test_at_best_pixel_pushes_toward_the_centre_with_the_minimum_distance():
    V = np.zeros((128, 128), np.float32)
    V[59:62, 59:62] = 0.5                            # o = (60, 60) is itself a candidate
    for decision in (es_decision(V), les_decision(V)):
        assert decision.fallbacks == (NO_OBSTACLES, AT_BEST_PIXEL)
        assert decision.best_pixel == (60, 60)
        assert decision.theta == pytest.approx(-math.pi / 4)   # toward (63.5, 63.5): +x and -y
        assert decision.distance == 0.02 and decision.action[1] == pytest.approx(-1)


def test_at_best_pixel_at_the_centre_gives_theta_zero():
    V = np.zeros((33, 33), np.float32)
    V[16, 16] = 0.5
    decision = es_decision(V, config_for(33))
    assert decision.fallbacks == (NO_OBSTACLES, AT_BEST_PIXEL)
    assert decision.theta == 0 and decision.distance == 0.02


def test_full_map_with_one_target_pixel():
    V = np.ones((128, 128), np.float32)
    V[40, 90] = 0.5
    for decision in (es_decision(V), les_decision(V)):
        assert decision.fallbacks == (AT_BEST_PIXEL,)
        assert decision.best_pixel == (40, 90)
        assert decision.theta == pytest.approx(math.atan2(40 - 63.5, 63.5 - 90))
        _check_decision(decision, V, SingulationConfig())


def test_empty_window_falls_back_to_global_es():
    V = np.ones((128, 128), np.float32)
    V[0, 0] = V[127, 127] = 0.5                      # o = (63.5, 63.5), in the middle of the clutter
    les = les_decision(V)
    assert les.fallbacks == (EMPTY_WINDOW,)
    assert les.local_map.max() == 0
    es = es_decision(V)
    assert les.best_pixel == es.best_pixel == (0, 0)  # a tie with (127, 127), broken in row-major order
    assert les.theta == pytest.approx(3 * math.pi / 4) and les.distance == 0.10
    np.testing.assert_array_equal(les.action, es.action)
    assert les.map is les.esm


@pytest.mark.parametrize("local", [False, True])
def test_flat_map_pushes_toward_the_centre(local):
    V = np.array([[0.5, 0], [0, 0]], np.float32)     # 2 x 2, no obstacle: the LDM is 0.5 everywhere
    decision = decide(V, local=local, config=config_for(2))
    expected = (NO_OBSTACLES, EMPTY_WINDOW, FLAT_MAP) if local else (NO_OBSTACLES, FLAT_MAP)
    assert decision.fallbacks == expected
    assert decision.best_pixel is None and len(decision.candidates) == 0
    assert decision.theta == pytest.approx(-math.pi / 4) and decision.distance == 0.02
    one = decide(np.array([[0.5]]), local=local, config=config_for(1))
    assert FLAT_MAP in one.fallbacks and one.theta == 0


def test_target_at_the_border_and_partly_outside():
    V = np.zeros((128, 128), np.float32)
    V[0:2, 0:3] = 0.5                                # the visible part of a target cut by the image corner
    V[5:20, 0:30] = 1
    V[0:30, 10:14] = 1
    for decision in (es_decision(V), les_decision(V)):
        _check_decision(decision, V, SingulationConfig())
        assert decision.centroid == (0.5, 1.0)
    assert les_decision(V).window[0] == 0 and les_decision(V).window[2] == 0


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("V, message", [
    (np.zeros((4, 4, 1)), "2-D"),
    (np.zeros(16), "2-D"),
    (np.zeros((4, 5)), "square"),
    (np.zeros((0, 0)), "empty"),
    (np.where(np.eye(4), np.nan, 0.5), "NaN"),
    (np.full((4, 4), 0.3), "0, 0.5 or 1"),
    (np.full((4, 4), 2.0), "0, 0.5 or 1"),
    ([["a", "b"], ["c", "d"]], "numeric"),
])
def test_bad_visual_state_raises(V, message):
    for function in (obstacle_mask, empty_space_map, target_centroid):
        with pytest.raises(ValueError, match=message):
            function(V)
    with pytest.raises(ValueError, match=message):
        es_action(V, config_for(4))


def test_missing_target_raises():
    V = np.zeros((128, 128), np.float32)
    V[:10] = 1
    for function in (target_centroid, es_action, les_action):
        with pytest.raises(ValueError, match="no target"):
            function(V)


def test_bad_parameters_raise():
    V = np.zeros((128, 128), np.float32)
    V[5, 5] = 0.5
    with pytest.raises(ValueError, match="image_size"):
        es_action(V, config_for(64))
    # the heuristics' parameters are HeuristicsConfig's fields: its declaration refuses them, in its words
    with pytest.raises(ValueError, match=r"^heuristics config: threshold must be a finite number >= 0 and < 1"):
        es_action(V, threshold=1.0)
    with pytest.raises(ValueError, match=r"^heuristics config: window_fraction must be a finite number > 0"):
        les_action(V, window_fraction=0)
    with pytest.raises(ValueError, match="mask"):
        obstacle_distance_map(np.zeros(5))
    with pytest.raises(ValueError, match="mask"):
        contour_image(np.full((3, 3), 0.5))
    with pytest.raises(ValueError, match="shape"):
        limits_distance_map((0, 4))


def test_decision_arrays_are_read_only():
    V = np.zeros((32, 32), np.float32)
    V[3, 3] = 0.5
    decision = les_decision(V, config_for(32))
    for array in (decision.action, decision.candidates, decision.esm, decision.local_map):
        with pytest.raises(ValueError):
            array[0] = 0
    action = es_action(V, config_for(32))
    action[0] = 0.25                                 # the plain action is the caller's own copy


def test_a_decision_is_the_same_whether_or_not_its_map_was_kept_from_the_call_before():
    """The last empty space map is kept for the next decision on the same V (an evaluation decides twice on
    every state): every field must be what a fresh computation gives, also after the caller changed V in place."""
    import singlib.heuristics as heuristics
    from singlib.env import SingulationEnv

    def fields(decision):
        return (decision.action.tobytes(), decision.theta, decision.distance, decision.distance_px,
                decision.centroid, decision.best_pixel, decision.candidates.tobytes(), decision.esm.tobytes(),
                None if decision.local_map is None else decision.local_map.tobytes(), decision.window,
                decision.fallbacks)

    def fresh(V, local):
        heuristics._last_map[0] = None
        return fields(decide(V, local=local))

    env = SingulationEnv()
    _, info = env.reset(seed=11)
    V = info["visual_state"].astype(np.float64)          # float64 and contiguous: validation does not copy it
    for local in (False, True):
        expected = fresh(V, local)
        assert fields(decide(V, local=local)) == expected                   # kept from the call before
        assert fields(decide_both(V)[int(local)]) == expected
    V[:10, :10] = 1.0                                                        # the caller's array changes
    for local in (False, True):
        changed = fields(decide(V, local=local))
        assert changed == fresh(V, local) and changed != fresh(info["visual_state"], local)
