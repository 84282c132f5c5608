"""Geometry: the SAT overlap depth against Shapely, the walk along a ray, footprint distances, the friction radius."""

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from singlib.geometry import (Box, effective_friction_radius, first_free_along_ray, footprint_distances,
                              footprint_polygons, penetration_depths, rectangles_of)

coordinate = st.floats(-0.05, 0.05)
half = st.floats(0.003, 0.03)
angle = st.floats(0, 2 * math.pi)
boxes = st.builds(lambda x, y, yaw, length, width: Box(x, y, yaw, length, width, 0.01),
                  coordinate, coordinate, angle, half, half)


def _projection_oracle(a: Box, b: Box) -> float:
    """SAT by brute force: project all corners of both boxes on the four edge normals."""
    ca, cb = a.corners(), b.corners()
    axes = []
    for corners in (ca, cb):
        for i in range(2):
            edge = corners[i + 1] - corners[i]
            axes.append(np.array([-edge[1], edge[0]]) / np.linalg.norm(edge))
    overlaps = []
    for axis in axes:
        pa, pb = ca @ axis, cb @ axis
        # The shortest move along this axis that separates the two intervals (also when one contains the other).
        overlaps.append(min(pa.max() - pb.min(), pb.max() - pa.min()))
    return min(overlaps)


@settings(max_examples=300, deadline=None)
@given(boxes, boxes)
def test_overlap_depth_agrees_with_shapely_and_a_brute_force_oracle(a, b):
    depth = penetration_depths(rectangles_of([a]), rectangles_of([b]))[0, 0]
    assert math.isclose(depth, _projection_oracle(a, b), abs_tol=1e-12)
    pa, pb = footprint_polygons([a, b])
    if depth > 1e-9:
        assert pa.intersection(pb).area > 0
    elif depth < -1e-9:
        assert pa.intersection(pb).area == 0
        assert -depth <= pa.distance(pb) + 1e-9       # SAT separation is a lower bound on the gap
    assert math.isclose(penetration_depths(rectangles_of([b]), rectangles_of([a]))[0, 0], depth, abs_tol=1e-12)


def test_overlap_depth_of_axis_aligned_boxes_is_exact():
    a = Box(0.0, 0.0, 0.0, 0.02, 0.01, 0.01)
    b = Box(0.035, 0.0, 0.0, 0.02, 0.01, 0.01)   # overlap 5 mm along x
    c = Box(0.0, 0.05, 0.0, 0.02, 0.01, 0.01)    # 3 cm apart along y
    depth = penetration_depths(rectangles_of([a]), rectangles_of([b, c]))
    np.testing.assert_allclose(depth, [[0.005, -0.03]], atol=1e-12)


def test_footprint_distance_is_exact():
    a = Box(0.0, 0.0, 0.0, 0.02, 0.01, 0.01)
    corner = Box(0.05, 0.04, math.pi / 4, 0.01, 0.01, 0.01)
    d = footprint_distances(a, [corner])[0]
    expected = shapely.distance(*footprint_polygons([a, corner]))
    assert d == expected and d > 0


def test_friction_radius_matches_numerical_integration():
    for a, b in ((0.03, 0.01), (0.02, 0.02), (0.015, 0.01)):
        n = 600
        u = (np.arange(n) + 0.5) / n * 2 - 1
        gx, gy = np.meshgrid(u * a, u * b)
        assert math.isclose(effective_friction_radius(a, b), np.mean(np.hypot(gx, gy)), rel_tol=1e-4)


def _first_free_by_penetration_depths(start, direction, distances, yaw, half_length, half_width, obstacles,
                                      clearance):
    """The first free spot by the definition: every spot's penetration_depths against every obstacle at once."""
    centres = start[None, :] + distances[:, None] * direction[None, :]
    spots = np.column_stack([centres, np.tile([yaw, half_length, half_width], (len(distances), 1))])
    free = np.all(penetration_depths(spots, obstacles) <= -clearance, axis=1)
    return int(np.argmax(free)) if free.any() else None


def test_the_walk_along_a_ray_finds_the_spot_penetration_depths_finds():
    """first_free_along_ray walks spot by spot in Python floats; it must stop where the definition does, also
    when a spot touches an obstacle exactly (axis-aligned boxes on a grid) and for a clearance."""
    rng = np.random.default_rng(41)
    for trial in range(400):
        grid = trial % 2 == 0             # axis-aligned boxes on a grid of 2^-8 m (exact doubles): exact touches
        n = int(rng.integers(1, 14))
        yaws = np.zeros(n) if grid else rng.uniform(-math.pi, math.pi, n)
        centres = (rng.integers(-16, 17, (n, 2)) * 2.0 ** -8) if grid else rng.uniform(-0.06, 0.06, (n, 2))
        sizes = (rng.integers(1, 7, (n, 2)) * 2.0 ** -8) if grid else rng.uniform(0.003, 0.03, (n, 2))
        obstacles = np.column_stack([centres, yaws, sizes])
        yaw = 0.0 if grid else float(rng.uniform(-math.pi, math.pi))
        direction = np.array([1.0, 0.0]) if grid else np.array([math.cos(yaw), math.sin(yaw)])
        start = np.zeros(2) if grid else rng.uniform(-0.02, 0.02, 2)
        distances = (2.0 ** -8 if grid else 0.0025) * np.arange(int(rng.integers(1, 60)))
        half_length, half_width = (2.0 ** -8 * int(rng.integers(1, 5)),) * 2 if grid else rng.uniform(0.003, 0.02, 2)
        clearance = 0.0 if trial % 3 else 2.0 ** -9
        args = (start, direction, distances, yaw, half_length, half_width, obstacles, clearance)
        assert first_free_along_ray(*args) == _first_free_by_penetration_depths(*args), trial
