"""singlib.plotting: the three views of a state and a grid of frames, in the world's metres."""

import matplotlib.pyplot as plt
import numpy as np

from singlib import SingulationConfig
from singlib.env import SingulationEnv
from singlib.plotting import show_frames, show_views, table_extent


def test_the_extent_is_the_workspace_in_metres_with_plus_y_at_the_top():
    half = SingulationConfig().half_workspace
    assert table_extent() == (-half, half, -half, half)


def test_the_views_are_h_in_cm_m_and_v_side_by_side():
    _, info = SingulationEnv().reset(seed=0)
    fig = show_views(info, title="seed 0")
    try:
        titles = [ax.get_title() for ax in fig.axes[:3]]
        assert titles == ["heightmap H", "target mask M", "visual state V (0 / 0.5 / 1)"]
        heights = fig.axes[0].images[0].get_array()
        np.testing.assert_allclose(heights, info["heightmap"] * 100)
        assert fig.axes[0].images[0].get_extent() == list(table_extent())
        assert fig._suptitle.get_text() == "seed 0"
    finally:
        plt.close(fig)


def test_frames_fill_a_grid_row_by_row_and_leave_the_rest_blank():
    frames = [np.full((8, 8, 3), i, dtype=np.uint8) for i in range(7)]
    fig = show_frames(frames, captions=[f"f{i}" for i in range(7)], columns=3)
    try:
        assert len(fig.axes) == 9                                    # 3 rows of 3
        assert [ax.get_title() for ax in fig.axes] == [f"f{i}" for i in range(7)] + ["", ""]
        assert [len(ax.images) for ax in fig.axes] == [1] * 7 + [0, 0]
    finally:
        plt.close(fig)
