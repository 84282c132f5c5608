"""The map explorer's logic, driven through its controls without a notebook kernel."""

import math

import numpy as np
import pytest

from singlib.heuristics import es_decision, les_decision
from singlib.widgets import MapExplorer


@pytest.fixture
def explorer():
    return MapExplorer(seed=4)


def test_starts_on_the_seeded_scene(explorer):
    from singlib.env import SingulationEnv
    v = SingulationEnv().reset(seed=4)[1]["visual_state"]
    np.testing.assert_array_equal(explorer.result.visual_state, v)
    assert explorer.result.es.theta == es_decision(v).theta
    assert explorer.result.les.theta == les_decision(v).theta
    assert len(explorer.controls["object"].options) == len(explorer.boxes)


def test_threshold_slider_recomputes_the_candidates(explorer):
    many = len(explorer.result.es.candidates)
    explorer.controls["threshold"].value = 0.98
    assert explorer.result.threshold == pytest.approx(0.98)
    assert len(explorer.result.es.candidates) < many


def test_window_slider_changes_les_only(explorer):
    es_before = explorer.result.es.theta
    explorer.controls["window_fraction"].value = 1.0
    assert explorer.result.window_fraction == 1.0
    assert explorer.result.es.theta == es_before
    r0, r1, c0, c1 = explorer.result.les.window
    assert (r1 - r0) * (c1 - c0) > 0.25 * 128 * 128


def test_moving_the_selected_object_with_the_sliders(explorer):
    c = explorer.controls
    c["object"].value = 0
    assert c["x"].value == pytest.approx(explorer.boxes[0].x)
    c["x"].value = 0.2
    c["y"].value = -0.2
    assert explorer.boxes[0].x == pytest.approx(0.2) and explorer.boxes[0].y == pytest.approx(-0.2)
    rows, cols = np.nonzero(explorer.result.visual_state == 0.5)
    assert cols.mean() > 100 and rows.mean() > 100      # +x is right, -y is down
    assert explorer.result.es.centroid == pytest.approx((rows.mean(), cols.mean()))


def test_add_and_remove_obstacles_through_the_buttons():
    explorer = MapExplorer(seed=0)
    explorer.set_objects([{"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.02, 0.02, 0.01)}])
    assert "no_obstacles" in explorer.result.es.fallbacks
    explorer.controls["add"].click()
    assert len(explorer.boxes) == 2 and explorer.controls["object"].value == 1
    assert "no_obstacles" not in explorer.result.es.fallbacks
    # An obstacle right of the target pushes ES to the left half.
    explorer.move(1, x=0.06, y=0.0, yaw=0.0)
    assert abs(math.remainder(explorer.result.es.theta - math.pi, 2 * math.pi)) < math.pi / 2
    explorer.controls["remove"].click()
    assert len(explorer.boxes) == 1
    with pytest.raises(ValueError, match="target cannot be removed"):
        explorer.remove_object(0)


def test_changing_the_seed_loads_a_new_scene(explorer):
    before = explorer.result.visual_state.copy()
    explorer.controls["seed"].value = 5
    assert not np.array_equal(before, explorer.result.visual_state)


def test_the_figure_shows_three_panels(explorer):
    import matplotlib.pyplot as plt
    fig = explorer.figure()
    assert len(fig.axes) == 3
    plt.close(fig)
