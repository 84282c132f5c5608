"""The observation: the image-axis convention, H, M, V, the full state and the edge distances."""

import math

import numpy as np
import pytest

from singlib import Box, SingulationConfig
from singlib.observation import (edge_distances, full_state, heightmap_and_mask, observe, pixel_centres,
                                 pixel_to_world, visual_state, world_to_pixel)

CFG = SingulationConfig()


def test_image_axis_convention():
    # Column grows with +x, row grows with -y: the top-left pixel is the (-x, +y) corner of the table.
    s = CFG.pixel_size
    assert world_to_pixel([-0.25 + s / 2, 0.25 - s / 2]) == pytest.approx([0, 0])
    assert world_to_pixel([0.25 - s / 2, -0.25 + s / 2]) == pytest.approx([127, 127])
    right = Box(0.2, 0.0, 0.0, 0.02, 0.02, 0.01)
    top = Box(0.0, 0.2, 0.0, 0.02, 0.02, 0.01)
    _, m_right = heightmap_and_mask([right])
    _, m_top = heightmap_and_mask([top])
    rows, cols = np.nonzero(m_right)
    assert cols.mean() > 100 and abs(rows.mean() - 63.5) < 1
    rows, cols = np.nonzero(m_top)
    assert rows.mean() < 27 and abs(cols.mean() - 63.5) < 1


def test_pixel_world_round_trip():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.25, 0.25, (100, 2))
    np.testing.assert_allclose(pixel_to_world(world_to_pixel(xy)), xy, atol=1e-12)


def test_a_pixel_belongs_to_a_box_when_its_centre_is_inside():
    x, y = pixel_centres()
    rng = np.random.default_rng(3)
    for _ in range(50):
        b = Box(*rng.uniform(-0.27, 0.27, 2), rng.uniform(0, 6.3), 0.025, 0.012, 0.01)
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        u, v = c * (x - b.x) + s * (y - b.y), -s * (x - b.x) + c * (y - b.y)
        expected = (np.abs(u) <= b.half_length) & (np.abs(v) <= b.half_width)
        np.testing.assert_array_equal(heightmap_and_mask([b])[1], expected)


def test_heightmap_mask_and_visual_state():
    target = Box(0.0, 0.0, 0.4, 0.02, 0.015, 0.01)
    tall = Box(0.08, 0.0, 0.0, 0.02, 0.02, 0.02)
    short = Box(-0.08, 0.05, 1.0, 0.02, 0.01, 0.005)
    h, m = heightmap_and_mask([target, tall, short])
    assert h.dtype == np.float32 and h.shape == (128, 128)
    assert set(np.unique(h)) == {0.0, np.float32(0.01), np.float32(0.02), np.float32(0.04)}
    assert m.sum() == pytest.approx(0.04 * 0.03 / CFG.pixel_size ** 2, rel=0.1)
    v = visual_state(h, m)
    assert set(np.unique(v)) == {0.0, 0.5, 1.0}
    assert (v == 0.5).sum() == m.sum()
    assert (v == 1.0).sum() == pytest.approx((0.04 * 0.04 + 0.04 * 0.02) / CFG.pixel_size ** 2, rel=0.1)


def test_full_state_layout():
    target = Box(0.1, -0.05, 0.5, 0.02, 0.015, 0.01)
    near = Box(0.16, -0.05, 1.0, 0.02, 0.01, 0.005)
    nearer = Box(0.1, 0.0, 0.0, 0.02, 0.01, 0.015)
    far = Box(-0.2, 0.2, 0.0, 0.02, 0.01, 0.01)  # > 0.16 m away: left out
    state = full_state([target, near, nearer, far])
    assert state.shape == (144,) and state.dtype == np.float32
    rows = state[:140].reshape(14, 10)
    np.testing.assert_allclose(rows[0], [0, 0, 0, math.cos(0.25), 0, 0, math.sin(0.25), 0.02, 0.015, 0.01],
                               atol=1e-6)
    np.testing.assert_allclose(rows[1, :3], [0.0, 0.05, 0.005], atol=1e-6)   # nearest centre first
    np.testing.assert_allclose(rows[2, :3], [0.06, 0.0, -0.005], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(rows[1, 3:7]), 1.0, atol=1e-6)
    assert np.all(rows[3:] == 0)
    np.testing.assert_allclose(state[140:], edge_distances(target))


def test_edge_distances():
    d = edge_distances(Box(0.1, -0.05, 0.0, 0.02, 0.02, 0.01))
    np.testing.assert_allclose(d, [0.3, 0.7, 0.6, 0.4], atol=1e-6)


def test_observe_bundles_everything():
    views = observe([Box(0.0, 0.0, 0.0, 0.02, 0.02, 0.01)])
    assert set(views) == {"heightmap", "target_mask", "visual_state", "full_state", "edge_distances"}
