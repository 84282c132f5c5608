"""The paper's figures, one function each, all drawn through one style helper.

Every function returns a matplotlib Figure; ``save_figure(fig, name, out)``
writes ``<name>.png`` and ``<name>.pdf`` atomically. Images are drawn with
``extent`` in metres (x right, y up), so arrows are drawn in world coordinates.
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .config import SingulationConfig
from .heuristics import (contour_image, decide, empty_space_map, limits_distance_map, obstacle_distance_map,
                         obstacle_mask)
from .observation import pixel_to_world
from .plotting import table_extent

STYLE = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "image.cmap": "viridis",   # the paper: purple low, yellow high
}
POLICY_COLOURS = {"es": "#1f77b4", "les": "#ff7f0e", "rl": "#2ca02c", "rl-es": "#d62728", "rl-les": "#9467bd",
                  "random": "#7f7f7f"}


@contextmanager
def paper_style():
    """The shared style of every figure."""
    import matplotlib.pyplot as plt

    with plt.rc_context(STYLE):
        yield


def save_figure(fig, name: str, out: str | Path = "figures", formats=("png", "pdf")) -> list[Path]:
    """Save ``fig`` as out/<name>.<format> for each format, each written to a temporary file and renamed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out / f"{name}.{fmt}"
        tmp = out / f".{name}.tmp.{fmt}"
        fig.savefig(tmp, format=fmt, bbox_inches="tight")
        os.replace(tmp, path)
        paths.append(path)
    return paths


def _image(ax, image, config, title, **kwargs):
    shown = ax.imshow(image, extent=table_extent(config), interpolation="nearest", **kwargs)
    ax.set_title(title)
    ax.set_xticks([-0.25, 0, 0.25])
    ax.set_yticks([-0.25, 0, 0.25])
    return shown


def draw_decision(ax, decision, config: SingulationConfig = SingulationConfig(), colour: str = "white",
                  show_candidates: bool = True, label: str | None = None):
    """Draw a heuristic decision on an axis in world coordinates: candidates, o, p* and the push arrow.

    The arrow starts at the target centroid o and points along theta with the
    executed length d (clipped), so it shows the push, not only the pixel p*.
    """
    o = pixel_to_world(np.array(decision.centroid), config)
    if show_candidates and len(decision.candidates):
        c = pixel_to_world(decision.candidates.astype(float), config)
        ax.scatter(c[:, 0], c[:, 1], s=1, c=colour, alpha=0.35, linewidths=0)
    if decision.best_pixel is not None:
        p = pixel_to_world(np.array(decision.best_pixel, dtype=float), config)
        ax.plot(*p, marker="*", color=colour, markersize=9, markeredgecolor="black", markeredgewidth=0.5)
    d = decision.distance
    ax.annotate("", xy=(o[0] + d * math.cos(decision.theta), o[1] + d * math.sin(decision.theta)), xytext=tuple(o),
                arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.8})
    ax.plot(*o, marker="o", color="red", markersize=4)
    if label:
        ax.text(0.02, 0.02, label, transform=ax.transAxes, color="white", fontsize=7,
                bbox={"facecolor": "black", "alpha": 0.5, "pad": 1.5, "linewidth": 0})


def empty_space_map_figure(visual_state: np.ndarray, config: SingulationConfig = SingulationConfig()):
    """The paper's map stages: (a) obstacle mask, (b) contour, (c) ODT, (d) LDM, (e) ESM."""
    import matplotlib.pyplot as plt

    mask = obstacle_mask(visual_state)
    odt = obstacle_distance_map(mask)
    ldm = limits_distance_map(mask.shape)
    with paper_style():
        fig, axes = plt.subplots(1, 5, figsize=(13, 2.9))
        _image(axes[0], mask, config, "(a) obstacle mask", cmap="gray")
        _image(axes[1], contour_image(mask), config, "(b) contour C", cmap="gray")
        finite = np.where(np.isfinite(odt), odt, np.nan)
        _image(axes[2], finite, config, "(c) ODT (pixels)")
        _image(axes[3], ldm, config, "(d) LDM (pixels)")
        _image(axes[4], empty_space_map(visual_state), config, "(e) ESM, normalised", vmin=0, vmax=1)
        fig.tight_layout()
    return fig


def global_vs_local_figure(visual_state: np.ndarray, config: SingulationConfig = SingulationConfig(),
                           threshold: float = 0.9, window_fraction: float = 0.25):
    """(a) V, (b) ES on the global map, (c) LES on the local window: the paper's 'global vs local' figure."""
    import matplotlib.pyplot as plt

    es = decide(visual_state, local=False, config=config, threshold=threshold)
    les = decide(visual_state, local=True, config=config, threshold=threshold, window_fraction=window_fraction)
    with paper_style():
        fig, axes = plt.subplots(1, 3, figsize=(9.5, 3.2))
        _image(axes[0], visual_state, config, "(a) visual state V", cmap="gray", vmin=0, vmax=1)
        _image(axes[1], es.esm, config, "(b) ES: global map", vmin=0, vmax=1)
        draw_decision(axes[1], es, config,
                      label=f"theta {math.degrees(es.theta):.0f} deg, d {100 * es.distance:.1f} cm")
        _image(axes[2], les.map, config, "(c) LES: local map", vmin=0, vmax=max(float(les.map.max()), 1e-9))
        draw_decision(axes[2], les, config,
                      label=f"theta {math.degrees(les.theta):.0f} deg, d {100 * les.distance:.1f} cm")
        fig.tight_layout()
    return fig


def environment_figure(seed: int = 7, action=(0.2, 0.2), config: SingulationConfig = SingulationConfig()):
    """The paper's environment figure: a scene from above with the world frame, the finger and one push.

    The push of ``action`` is planned on the scene of ``seed`` and drawn with
    p1 (where the finger comes down), the direction theta from +x, and d (from
    the target centre to p2); nothing is simulated.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Arc, Polygon, Rectangle

    from .actions import action_to_push
    from .env import SingulationEnv
    from .geometry import box_corners
    from .push import plan_push
    from .render import height_colour

    env = SingulationEnv(config)
    env.reset(seed=seed)
    boxes = env.sim.boxes()
    theta, distance = action_to_push(action, config)
    plan = plan_push(boxes, theta, distance, config)
    half = config.half_workspace
    with paper_style():
        fig, ax = plt.subplots(figsize=(5.2, 5.2))
        ax.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, facecolor="#ece8de", edgecolor="black"))
        for b in sorted(boxes[1:], key=lambda b: b.height):
            ax.add_patch(Polygon(b.corners(), facecolor=np.array(height_colour(b.height, config)) / 255,
                                 edgecolor="black", linewidth=0.6))
        ax.add_patch(Polygon(boxes[0].corners(), facecolor="#f4b6b6", edgecolor="red", linewidth=2))
        finger = box_corners(np.array([[*plan.p1, theta]]), np.full((1, 2), config.finger_size / 2))[0]
        ax.add_patch(Polygon(finger, facecolor="#1f77b4", edgecolor="black", linewidth=0.6))
        ax.annotate("", xy=tuple(plan.p2), xytext=tuple(plan.p1),
                    arrowprops={"arrowstyle": "-|>", "color": "#1f77b4", "lw": 2})
        ax.text(*np.add(plan.p1, [0.008, -0.018]), r"$p_1$", color="#1f77b4", fontsize=11)
        c = np.array([boxes[0].x, boxes[0].y])
        ax.plot([c[0], c[0] + 0.06], [c[1], c[1]], color="black", lw=0.8, ls="--")
        ax.add_patch(Arc(tuple(c), 0.07, 0.07, theta1=0, theta2=math.degrees(theta) % 360, color="black"))
        ax.text(c[0] + 0.04, c[1] + 0.012, r"$\theta$", fontsize=11)
        normal = np.array([-math.sin(theta), math.cos(theta)]) * 0.012
        ax.annotate("", xy=tuple(plan.p2 + normal), xytext=tuple(c + normal),
                    arrowprops={"arrowstyle": "<->", "color": "black", "lw": 0.8})
        ax.text(*((c + plan.p2) / 2 + 2.2 * normal), r"$d$", fontsize=11)
        for vec, name in (((0.05, 0), "x"), ((0, 0.05), "y")):
            ax.annotate("", xy=vec, xytext=(0, 0), arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.2})
            ax.text(vec[0] * 1.15 - 0.004, vec[1] * 1.15 - 0.004, name, fontsize=9)
        ax.text(-0.018, -0.02, r"$T_w$", fontsize=10)
        ax.set_xlim(-half - 0.01, half + 0.01)
        ax.set_ylim(-half - 0.01, half + 0.01)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title("target (red), obstacles (darker = taller), finger and push")
        fig.tight_layout()
    return fig
