"""Small matplotlib helpers the notebooks share: the three views of a scene, a strip of frames.

Every image is drawn with ``extent`` in metres, so the axes read in world
coordinates (x right, y up), whatever the array's row order.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from .config import SingulationConfig


def table_extent(config: SingulationConfig = SingulationConfig()) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) in metres, for ``imshow(..., extent=...)`` with row 0 at the top (+y)."""
    half = config.half_workspace
    return (-half, half, -half, half)


def show_views(info: dict, config: SingulationConfig = SingulationConfig(), title: str | None = None):
    """H (cm), M and V of one state side by side; ``info`` is the env's info (or ``observe``'s dict).

    Returns the matplotlib Figure.
    """

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
    extent = table_extent(config)
    im = axes[0].imshow(info["heightmap"] * 100, extent=extent, cmap="viridis")
    fig.colorbar(im, ax=axes[0], fraction=0.046, label="height (cm)")
    axes[0].set_title("heightmap H")
    axes[1].imshow(info["target_mask"], extent=extent, cmap="gray")
    axes[1].set_title("target mask M")
    axes[2].imshow(info["visual_state"], extent=extent, cmap="gray", vmin=0, vmax=1)
    axes[2].set_title("visual state V (0 / 0.5 / 1)")
    for ax in axes:
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def show_frames(frames: list[np.ndarray], captions: list[str] | None = None, columns: int = 6):
    """RGB frames (e.g. ``env.render()``) in a grid; returns the Figure."""

    rows = max(1, -(-len(frames) // columns))
    fig, axes = plt.subplots(rows, columns, figsize=(2.3 * columns, 2.5 * rows), squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if i < len(frames):
            ax.imshow(frames[i])
            if captions:
                ax.set_title(captions[i], fontsize=8)
    fig.tight_layout()
    return fig
