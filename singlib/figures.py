"""The paper's figures, one function each, all drawn through one style helper.

Every function returns a matplotlib Figure; ``save_figure(fig, name, out)``
writes ``<name>.png`` and ``<name>.pdf`` atomically. Images are drawn with
``extent`` in metres (x right, y up), so arrows are drawn in world coordinates.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Arc, Polygon, Rectangle

from .actions import action_to_push
from .agents import BEYOND_POLICIES, LEARNED_POLICIES, POLICY_LABELS, POLICY_NAMES, shipped_model
from .config import SingulationConfig
from .env import SingulationEnv
from .files import atomic_open
from .geometry import box_corners
from .heuristics import (DEFAULT_THRESHOLD, DEFAULT_WINDOW_FRACTION,
    contour_image,
    decide,
    empty_space_map,
    limits_distance_map,
    obstacle_distance_map,
    obstacle_mask,
)
from .observation import codes_from_visual_state, pixel_to_world, visual_state_from_codes
from .plotting import table_extent
from .push import plan_push
from .render import TARGET_RGB, height_colour, render_scene
from .shifts import PAPER_WORLD, SHIFTS, study_worlds
from .similarity import HEURISTICS
from .stats import two_level_bootstrap
from .terminal import Ending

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
TARGET_COLOUR = tuple(v / 255 for v in TARGET_RGB)
POLICY_COLOURS = {"es": "#1f77b4", "les": "#ff7f0e", "rl": "#2ca02c", "rl-es": "#d62728", "rl-les": "#9467bd",
                  "random": "#7f7f7f", "bc-es": "#8c564b", "bc-les": "#e377c2", "rl-bc-es": "#bcbd22",
                  "rl-bc-les": "#17becf"}
"""One colour per policy, the paper's six and the agents beyond the paper (matplotlib's tab10)."""


@contextmanager
def paper_style():
    """The shared style of every figure."""

    with plt.rc_context(STYLE):
        try:
            yield
        finally:
            interactive = matplotlib.is_interactive()
    # rc_context restores every rcParam, 'interactive' too: if the first figure of a notebook is made in here, the
    # inline backend's switch to interactive mode is undone and later plt figures in the notebook never show.
    matplotlib.interactive(interactive)


def save_figure(fig, name: str, out: str | Path = "figures", formats=("png", "pdf")) -> list[Path]:
    """Save ``fig`` as out/<name>.<format> for each format, each written to a temporary file and renamed. The same
    figure gives the same bytes every time: a PDF carries no creation date (so its digest changes only with it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out / f"{name}.{fmt}"
        metadata = {"CreationDate": None} if fmt == "pdf" else None
        with atomic_open(path, "wb") as f:
            fig.savefig(f, format=fmt, bbox_inches="tight", metadata=metadata)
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

    mask = obstacle_mask(visual_state)
    odt = obstacle_distance_map(mask)
    ldm = limits_distance_map(mask.shape)
    with paper_style():
        fig, axes = plt.subplots(1, 5, figsize=(13, 2.9))
        _image(axes[0], mask, config, "(a) obstacle mask", cmap="gray")
        _image(axes[1], contour_image(mask), config, "(b) contour C", cmap="gray")
        finite = np.where(np.isfinite(odt), odt, np.nan)
        maps = (_image(axes[2], finite, config, "(c) ODT"), _image(axes[3], ldm, config, "(d) LDM"),
                _image(axes[4], empty_space_map(visual_state), config, "(e) ESM, normalised", vmin=0, vmax=1))
        for ax, shown, label in zip(axes[2:], maps, ("pixels to the nearest obstacle", "pixels to the table edge",
                                                     "min(ODT, LDM) / max"), strict=True):
            bar = fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.03)
            bar.set_label(label, fontsize=7)
            bar.ax.tick_params(labelsize=6)
        fig.tight_layout()
    return fig


def global_vs_local_figure(visual_state: np.ndarray, config: SingulationConfig = SingulationConfig(),
                           threshold: float = DEFAULT_THRESHOLD, window_fraction: float = DEFAULT_WINDOW_FRACTION):
    """(a) V, (b) ES on the global map, (c) LES on the local window: the paper's 'global vs local' figure."""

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


def visual_state_figure(seed: int = 7, autoencoder_path=None, config: SingulationConfig = SingulationConfig()):
    """The paper's state figure: H, M, V of one scene and the autoencoder's reconstruction V_dec."""


    _, info = SingulationEnv(config).reset(seed=seed)
    from .autoencoder import load_autoencoder, reconstruct     # the learning layer (torch): this figure only

    model = load_autoencoder(autoencoder_path or shipped_model("autoencoder")).model
    decoded = visual_state_from_codes(reconstruct(model, codes_from_visual_state(info["visual_state"])))
    with paper_style():
        fig, axes = plt.subplots(1, 4, figsize=(12, 3.1))
        shown = _image(axes[0], info["heightmap"] * 100, config, "heightmap H (cm)")
        fig.colorbar(shown, ax=axes[0], fraction=0.046)
        _image(axes[1], info["target_mask"], config, "target mask M", cmap="gray")
        _image(axes[2], info["visual_state"], config, "visual state V", cmap="gray", vmin=0, vmax=1)
        _image(axes[3], decoded, config, r"reconstruction $V_{dec}$", cmap="gray", vmin=0, vmax=1)
        fig.tight_layout()
    return fig


def seed_interval(runs: list[dict]) -> tuple[float, float]:
    """The 95 % interval of the mean success over several seeds' evaluations: the two-level bootstrap of their
    episode records (seeds, then scenes), or the aggregates' own ``success_seed_ci`` when given aggregates."""
    if all("records" in r for r in runs):
        return two_level_bootstrap([[rec["terminal"] == Ending.SINGULATED for rec in r["records"]] for r in runs])
    return tuple(runs[0]["success_seed_ci"])


def success_figure(results: list[dict], paper: dict | None = None):
    """(a) success rate with 95 % Wilson intervals, (b) mean pushes with their standard deviation.

    results: evaluation results (``singlib.evaluation.evaluate``, ``evaluate_policy``), or per-policy aggregates with
    the same keys; several results of one policy (training seeds) are shown as dots around their mean, with the
    two-level bootstrap interval over seeds (``singlib.stats.two_level_bootstrap``, within [0, 100] %). Any policy
    that is not the paper's (a learner's own) comes first, in the order given, then the paper's in its order.
    paper: optional {policy: (success %, mean pushes)} drawn as black ticks.
    """

    known = ("es", "les", "rl", "rl-es", "rl-les", "random")
    order = list(dict.fromkeys(r["policy"] for r in results if r["policy"] not in known))
    order += [p for p in known if any(r["policy"] == p for r in results)]
    with paper_style():
        fig, (ax_s, ax_p) = plt.subplots(1, 2, figsize=(9, 3.3))
        for i, policy in enumerate(order):
            runs = [r for r in results if r["policy"] == policy]
            rates = np.array([100 * r["success_rate"] for r in runs])
            colour = POLICY_COLOURS.get(policy, "grey")
            if len(runs) == 1:
                lo, hi = (100 * v for v in runs[0]["success_ci"])
                ax_s.bar(i, rates[0], color=colour, yerr=[[max(rates[0] - lo, 0)], [max(hi - rates[0], 0)]], capsize=4)
            else:  # seeds: the mean, its 95 % interval over seeds, and each seed as a dot
                lo, hi = (100 * v for v in seed_interval(runs))
                mean = rates.mean()
                ax_s.bar(i, mean, color=colour, yerr=[[max(mean - lo, 0)], [max(hi - mean, 0)]], capsize=4)
                ax_s.scatter(np.full(len(rates), i), rates, color="black", s=10, zorder=3)
            pushes = np.array([r["mean_pushes"] for r in runs])
            spread = np.mean([r["std_pushes"] for r in runs])
            ax_p.bar(i, pushes.mean(), color=colour, yerr=spread, capsize=4)
            if paper and policy in paper:
                ax_s.plot([i - 0.4, i + 0.4], [paper[policy][0]] * 2, color="black", lw=1.5)
                if paper[policy][1] is not None:
                    ax_p.plot([i - 0.4, i + 0.4], [paper[policy][1]] * 2, color="black", lw=1.5)
        for ax in (ax_s, ax_p):
            ax.set_xticks(range(len(order)), [POLICY_LABELS.get(p, p) for p in order],
                          rotation=30 if any(len(p) > 7 for p in order) else 0)
        ax_s.set_ylabel("success rate (%)")
        ax_s.set_ylim(0, 105)
        ax_s.set_title("(a) success, 95 % CI" + (" (black: paper)" if paper else ""))
        ax_p.set_ylabel("pushes per success")
        ax_p.set_title("(b) mean number of actions, +- std" + (" (black: paper)" if paper else ""))
        if paper:
            ax_s.legend(handles=[Line2D([], [], color="black", lw=1.5, label="the paper's value")],
                        loc="lower right", fontsize=7)
        fig.tight_layout()
    return fig


def ablation_figure(groups: dict, checkpoints=("best", "last"), paper: dict | None = None):
    """Success per training seed of RL, RL-ES and RL-LES in each ablation group, one panel per checkpoint rule.

    groups: {group name: {policy: {checkpoint: aggregate dict with success_per_seed and success_rate}}}, as in
    ``experiments/ablations.py``'s ablations.json. Each seed is a dot, the mean a bar; paper: optional
    {policy: (success %, ...)} drawn as black ticks.
    """

    policies = ("rl", "rl-es", "rl-les")
    names = list(groups)
    width = 0.8 / len(policies)
    with paper_style():
        fig, axes = plt.subplots(1, len(checkpoints), figsize=(4.2 * len(checkpoints), 3.3), sharey=True, squeeze=False)
        for ax, checkpoint in zip(axes[0], checkpoints, strict=True):
            for g, name in enumerate(names):
                for k, policy in enumerate(policies):
                    entry = groups[name].get(policy)
                    if entry is None:
                        continue
                    x = g + (k - (len(policies) - 1) / 2) * width
                    rates = 100 * np.asarray(entry[checkpoint]["success_per_seed"])
                    ax.bar(x, rates.mean(), width * 0.9, color=POLICY_COLOURS[policy],
                           label=policy.upper() if g == 0 else None)
                    ax.scatter(np.full(rates.size, x), rates, color="black", s=9, zorder=3)
                    if paper and policy in paper:
                        ax.plot([x - width / 2, x + width / 2], [paper[policy][0]] * 2, color="black", lw=1.2)
            ax.set_xticks(range(len(names)), names)
            ax.set_ylim(80, 100)
            ax.set_title(f"checkpoint: {checkpoint}")
        axes[0][0].set_ylabel("success rate (%), dots: seeds")
        axes[0][0].legend(loc="lower left", fontsize=7)
        fig.tight_layout()
    return fig


def error_distribution_figure(errors: dict, bins: int = 20):
    """The paper's error histograms: (a) e(RL, ES) and e(RL-ES, ES); (b) e(RL, LES) and e(RL-LES, LES).

    errors: {(policy, heuristic): array of e}, e.g. {("rl", "es"): ..., ("rl-es", "es"): ..., ...}.
    Drawn as densities so that policies with different numbers of pushes compare.
    """

    edges = np.linspace(0, 1, bins + 1)
    with paper_style():
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
        for ax, heuristic, shaped, tag in ((axes[0], "es", "rl-es", "(a)"), (axes[1], "les", "rl-les", "(b)")):
            for policy, colour in (("rl", "#1f77b4"), (shaped, "#ff7f0e")):
                e = errors.get((policy, heuristic))
                if e is None or len(e) == 0:
                    continue
                ax.hist(e, bins=edges, density=True, alpha=0.6, color=colour,
                        label=f"e({policy.upper()}, {heuristic.upper()}), mean {np.mean(e):.3f}")
            ax.axvline(0.2, color="black", lw=0.8, ls=":")
            ax.set_xlabel(r"$e(\theta_p, \theta_h)$")
            ax.set_title(f"{tag} against {heuristic.upper()}")
            ax.legend(fontsize=7)
        axes[0].set_ylabel("density")
        fig.tight_layout()
    return fig


def transitions_figure(seed: int, policies: dict, config: SingulationConfig = SingulationConfig()):
    """The paper's transitions figure: one scene, each policy's first push as an arrow, and the next state.

    policies: {name: policy} (anything with ``act``). Row 1: the initial scene with every push
    (the arrow runs from p1 to p2); row 2: the state after each policy's push.
    """


    env = SingulationEnv(config)
    env.reset(seed=seed)
    start = render_scene(env.sim.boxes(), config, size=320)
    names = list(policies)
    with paper_style():
        fig, axes = plt.subplots(2, len(names) + 1, figsize=(2.6 * (len(names) + 1), 5.4), squeeze=False)
        axes[0, 0].imshow(start, extent=table_extent(config))
        axes[0, 0].set_title("(a) initial state")
        axes[1, 0].axis("off")
        for k, name in enumerate(names, start=1):
            policy = policies[name]
            policy.reset(seed)
            _, first_info = env.reset(seed=seed)
            _, _, _, _, after = env.step(policy.act(first_info["visual_state"], first_info))
            plan = env.last_plan
            axes[0, k].imshow(start, extent=table_extent(config))
            axes[0, k].annotate("", xy=tuple(plan.p2), xytext=tuple(plan.p1),
                                arrowprops={"arrowstyle": "-|>", "color": POLICY_COLOURS.get(name, "black"),
                                            "lw": 2})
            axes[0, k].set_title(f"(b) {name.upper()}")
            axes[1, k].imshow(render_scene(env.sim.boxes(), config, size=320), extent=table_extent(config))
            axes[1, k].set_title(f"(c) after {name.upper()}" + (f": {after['terminal']}" if after["terminal"] else ""))
        for ax in axes.ravel():
            ax.set_xticks([])
            ax.set_yticks([])
        handles = [Line2D([], [], color=POLICY_COLOURS.get(name, "black"), lw=2, marker=">", markersize=5,
                          label=f"{name.upper()}'s first push (p1 to p2)") for name in names]
        handles += [Line2D([], [], color="none", marker="s", markerfacecolor=TARGET_COLOUR, markersize=7,
                           label="target"),
                    Line2D([], [], color="none", marker="s", markerfacecolor="#28324b", markersize=7,
                           label="obstacles (darker = taller)")]
        axes[1, 0].legend(handles=handles, loc="center", fontsize=7, frameon=False)
        fig.tight_layout()
    return fig


def plot_learning_curves(source, title: str | None = None):
    """Critic loss, actor loss and mean Q, and validation success per epoch -> matplotlib Figure.

    source: a path to log.csv, or a history dict as returned by train_ddpg.
    """
    from .ddpg_training import read_log                       # the learning layer (torch): only for a training log

    history = read_log(source) if isinstance(source, (str, Path)) else source
    epochs = history["epoch"]
    fig = Figure(figsize=(11, 3.2), layout="constrained")
    ax_critic, ax_actor, ax_val = fig.subplots(1, 3)
    ax_critic.plot(epochs, history["critic_loss"], marker=".")
    ax_critic.set(xlabel="epoch", ylabel="critic loss (MSE)", yscale="log", title="critic")
    ax_actor.plot(epochs, history["actor_loss"], marker=".", label="actor loss")
    ax_actor.plot(epochs, history["mean_q"], marker=".", label="mean Q(s, a) of data")
    ax_actor.set(xlabel="epoch", title="actor")
    ax_actor.legend(fontsize="small")
    val = np.asarray(history["validation"], float)
    if np.isfinite(val).any():
        ax_val.plot(epochs, val, marker="o")
        best = int(np.nanargmax(val))
        ax_val.plot(epochs[best], val[best], "r*", markersize=12, label=f"best: epoch {int(epochs[best])}")
        ax_val.legend(fontsize="small")
    else:
        ax_val.text(0.5, 0.5, "no validation", ha="center", va="center", transform=ax_val.transAxes)
    ax_val.set(xlabel="epoch", ylabel="success rate", title="validation")
    if title:
        fig.suptitle(title)
    return fig


def validation_curves_figure(logs: dict, validation_scenes: int | None = None):
    """Validation success per epoch of every trained agent, one panel per policy -> matplotlib Figure.

    logs: {policy ('rl', 'rl-es', 'rl-les'): [log.csv path or history dict, one per training seed]}.
    Each seed is a line and its best epoch (the checkpoint that is evaluated as "best") a star.
    validation_scenes: when given, the binomial standard error of one validation score at 95 % success is
    drawn as a grey band, to show how much of the epoch-to-epoch movement is noise.
    """
    from .ddpg_training import read_log                       # the learning layer (torch): only for training logs

    histories = {p: [read_log(s) if isinstance(s, (str, Path)) else s for s in sources]
                 for p, sources in logs.items() if sources}
    fig = Figure(figsize=(3.2 * max(len(histories), 1), 3), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(len(histories), 1), sharey=True))
    for ax, (policy, runs) in zip(axes, histories.items(), strict=False):   # no logs: one empty panel
        if validation_scenes:
            band = 100 * math.sqrt(0.95 * 0.05 / validation_scenes)
            ax.axhspan(95 - band, 95 + band, color="grey", alpha=0.2, lw=0,
                       label=f"95 % +- 1 s.e. ({validation_scenes} scenes)")
        for seed, history in enumerate(runs):
            scores = 100 * np.asarray(history["validation"], float)
            epochs = np.asarray(history["epoch"])
            shade = 0.45 + 0.55 * seed / max(len(runs) - 1, 1)
            ax.plot(epochs, scores, color=POLICY_COLOURS.get(policy, "grey"), alpha=shade, lw=1, label=f"seed {seed}")
            if np.isfinite(scores).any():
                best = int(np.nanargmax(scores))
                ax.plot(epochs[best], scores[best], "*", color="black", markersize=8)
        ax.set(title=policy.upper(), xlabel="epoch")
        ax.legend(fontsize=6, loc="lower right")
    axes[0].set_ylabel("validation success (%)" + (f", {validation_scenes} scenes" if validation_scenes else ""))
    return fig


def shift_figure(rows: list[dict]):
    """Success vs shift level with 95 % Wilson intervals, one panel per shift, one line per policy.

    rows: dicts with policy, shift (a ``singlib.shifts.SHIFTS`` name, None for the paper's world), level,
    success_rate and success_ci (fractions), as ``experiments/shift_study.py`` writes them. The paper's world is
    drawn in every panel at the shift's identity level (dotted line); a scene shift's scenes are drawn afresh, so
    only the sensing shifts' points share the paper world's scenes.
    """
    names = [name for name in SHIFTS if any(r["shift"] == name for r in rows)]
    policies = [p for p in POLICY_COLOURS if any(r["policy"] == p for r in rows)]
    columns = min(4, max(1, len(names)))
    lines = math.ceil(len(names) / columns)
    with paper_style():
        fig, axes = plt.subplots(lines, columns, figsize=(2.6 * columns, 2.3 * lines), squeeze=False)
        for ax, name in zip(axes.flat, names, strict=False):
            shift = SHIFTS[name]
            ax.axvline(shift.identity, color="0.75", lw=0.8, ls=":")           # the paper's world
            levels = [shift.identity] + [r["level"] for r in rows if r["shift"] == name]
            span = (max(levels) - min(levels)) or 1.0
            for k, policy in enumerate(policies):
                points = [(shift.identity, r) for r in rows if r["policy"] == policy and r["shift"] is None]
                points += [(r["level"], r) for r in rows if r["policy"] == policy and r["shift"] == name]
                points.sort(key=lambda p: p[0])
                if not points:
                    continue
                x = np.array([p[0] for p in points], float)
                y = np.array([100 * p[1]["success_rate"] for p in points])
                ci = np.array([[100 * c for c in p[1]["success_ci"]] for p in points])
                jitter = (k - (len(policies) - 1) / 2) * 0.012 * span    # so the intervals do not hide each other
                ax.errorbar(x + jitter, y, yerr=[np.maximum(y - ci[:, 0], 0), np.maximum(ci[:, 1] - y, 0)],
                            color=POLICY_COLOURS[policy], marker="o", ms=3, lw=1, capsize=2,
                            label=POLICY_LABELS[policy])
            ax.set_title(f"{name} ({shift.kind})")
            ax.set_xlabel(shift.unit)
            ax.set_ylim(0, 102)
        spare = list(axes.flat[len(names):])
        for ax in spare:
            ax.axis("off")
        for ax in axes[:, 0]:
            ax.set_ylabel("success (%)")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        if spare:                     # the legend fills the empty panels of the last line
            fig.tight_layout()
            boxes = [ax.get_position() for ax in spare]
            centre = ((min(b.x0 for b in boxes) + max(b.x1 for b in boxes)) / 2,
                      (min(b.y0 for b in boxes) + max(b.y1 for b in boxes)) / 2)
            fig.legend(handles, labels, loc="center", ncol=min(len(policies), 2 * len(spare)), frameon=False,
                       bbox_to_anchor=centre, title="policy")
        else:                         # under the panels
            legend_lines = math.ceil(len(policies) / 6)
            fig.legend(handles, labels, loc="lower center", ncol=math.ceil(len(policies) / legend_lines),
                       frameon=False, bbox_to_anchor=(0.5, -0.02))
            fig.tight_layout(rect=(0, 0.05 * legend_lines, 1, 1))
    return fig


def shift_grid_figure(rows: list[dict]):
    """The whole shift study at a glance: success % of every policy (columns) in every world (rows), the paper's
    world first, as a coloured grid with the numbers written in; an empty square was not run.

    rows: as ``shift_figure`` takes them (policy, world, success_rate; the world names of
    ``singlib.shifts.shift_label``, 'paper' for the unshifted one).
    """
    policies = [p for p in POLICY_NAMES if any(r["policy"] == p for r in rows)]
    worlds = [w for w in study_worlds() if any(r["world"] == w for r in rows)]
    grid = np.full((len(worlds), len(policies)), np.nan)
    for r in rows:
        if r["policy"] in policies and r["world"] in worlds:
            grid[worlds.index(r["world"]), policies.index(r["policy"])] = 100 * r["success_rate"]
    with paper_style():
        fig, ax = plt.subplots(figsize=(1.0 + 0.62 * len(policies), 0.8 + 0.27 * len(worlds)))
        image = ax.imshow(grid, cmap="viridis", vmin=min(50.0, np.nanmin(grid)), vmax=100, aspect="auto")
        for (i, j), value in np.ndenumerate(grid):
            if not np.isnan(value):
                ax.text(j, i, f"{value:.0f}", ha="center", va="center", fontsize=7,
                        color="black" if value > 80 else "white")
        ax.set_xticks(range(len(policies)), [POLICY_LABELS[p] for p in policies], rotation=45, ha="right")
        ax.set_yticks(range(len(worlds)), ["the paper's" if w == PAPER_WORLD else w for w in worlds])
        ax.axhline(0.5, color="white", lw=2)
        fig.colorbar(image, ax=ax, label="success (%)", fraction=0.05, pad=0.02)
        fig.tight_layout()
    return fig


def beyond_success_figure(results: dict):
    """Success on the evaluation scenes of the paper's policies and of the agents beyond the paper, best checkpoint
    and last epoch side by side: the mean over seeds with its pooled 95 % Wilson interval, each seed's rate as an
    open dot beside it, the new agents shaded.

    results: ``singlib.beyond.beyond_results``'s dict (results/beyond/results.json): its ``aggregates`` and
    ``aggregates_last``, {policy: ``singlib.evaluation.aggregate``} with success rates as fractions.
    """
    order = (*HEURISTICS, *LEARNED_POLICIES, *BEYOND_POLICIES)
    with paper_style():
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharey=True)
        for ax, key, title in zip(axes, ("aggregates", "aggregates_last"), ("best checkpoint", "last epoch"),
                                  strict=True):
            shown = [p for p in order if p in results[key]]
            for i, policy in enumerate(shown):
                agg = results[key][policy]
                rate, (low, high) = 100 * agg["success_rate"], (100 * v for v in agg["success_ci"])
                ax.errorbar(i, rate, yerr=[[rate - low], [high - rate]], fmt="o", capsize=3,
                            color=POLICY_COLOURS[policy])
                if agg["seeds"] > 1:
                    ax.plot([i + 0.2] * agg["seeds"], [100 * s for s in agg["success_per_seed"]], "o", ms=3,
                            mfc="none", color=POLICY_COLOURS[policy])
            ax.set_xticks(range(len(shown)), [POLICY_LABELS[p] for p in shown], rotation=45, ha="right")
            new = [i for i, p in enumerate(shown) if p in BEYOND_POLICIES]
            if new:
                ax.axvspan(min(new) - 0.5, max(new) + 0.5, color="0.93", zorder=-1)
            ax.set_title(title)
        axes[0].set_ylabel("success on the evaluation scenes (%)")
        fig.suptitle("the paper's policies, then (shaded) the new uses of the heuristic", fontsize=9)
        fig.tight_layout()
    return fig
