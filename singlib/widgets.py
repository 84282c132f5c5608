"""The interactive map explorer: move or add obstacles, tune the threshold and the window, watch ES and LES.

All the logic is in ``MapExplorer`` and works without a notebook kernel:
set a control's value and ``explorer.result`` is recomputed (a unit test does
exactly that). ``explorer.widget()`` lays the controls out with ipywidgets;
the figure is redrawn on every change only once the widget is displayed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import ipywidgets as w
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

from .config import SingulationConfig
from .env import SingulationEnv
from .figures import global_vs_local_figure
from .geometry import Box
from .heuristics import HeuristicDecision, decide
from .observation import heightmap_and_mask, visual_state
from .scene import boxes_from_dicts


@dataclass(frozen=True)
class ExplorerResult:
    """What the explorer shows: V, the ES and LES decisions, and the settings that produced them."""

    visual_state: np.ndarray
    es: HeuristicDecision
    les: HeuristicDecision
    threshold: float
    window_fraction: float


class MapExplorer:
    """A scene (boxes, target first) and the heuristic settings, with ipywidgets controls bound to them.

    Changing a control (seed, threshold, window fraction, the selected
    object's x / y / yaw) updates the scene and recomputes ``result``.
    Positions are metres; the scene is not simulated, only observed, so any
    placement (even overlapping) can be explored.
    """

    def __init__(self, seed: int = 0, config: SingulationConfig | None = None, threshold: float = 0.9,
                 window_fraction: float = 0.25):
        self.config = config or SingulationConfig()
        half = self.config.half_workspace
        self.boxes: list[Box] = []
        self.result: ExplorerResult | None = None
        self._figure_output = None
        self._updating = False
        self.controls = {
            "seed": w.BoundedIntText(value=seed, min=0, max=2 ** 31 - 1, description="seed"),
            "threshold": w.FloatSlider(value=threshold, min=0.5, max=0.99, step=0.01, description="threshold"),
            "window_fraction": w.FloatSlider(value=window_fraction, min=0.05, max=1.0, step=0.05,
                                             description="LES window"),
            "object": w.Dropdown(options=[("target", 0)], value=0, description="object"),
            "x": w.FloatSlider(value=0.0, min=-half, max=half, step=0.002, description="x (m)"),
            "y": w.FloatSlider(value=0.0, min=-half, max=half, step=0.002, description="y (m)"),
            "yaw": w.FloatSlider(value=0.0, min=-math.pi, max=math.pi, step=0.05, description="yaw (rad)"),
            "add": w.Button(description="add obstacle"),
            "remove": w.Button(description="remove object"),
        }
        c = self.controls
        c["seed"].observe(lambda change: self.load_seed(change["new"]), names="value")
        for name in ("threshold", "window_fraction"):
            c[name].observe(lambda change: self.update(), names="value")
        c["object"].observe(lambda change: self._select(change["new"]), names="value")
        for name in ("x", "y", "yaw"):
            c[name].observe(lambda change: self._move_selected(), names="value")
        c["add"].on_click(lambda button: self.add_obstacle())
        c["remove"].on_click(lambda button: self.remove_object(c["object"].value))
        self.load_seed(seed)

    # --- the scene ------------------------------------------------------------------------
    def load_seed(self, seed: int):
        """Replace the scene by the random scene of ``seed`` (as ``env.reset(seed=seed)`` draws it)."""
        env = SingulationEnv(self.config)
        env.reset(seed=int(seed))
        self.set_boxes(env.sim.boxes())

    def set_objects(self, objects: list[dict]):
        """Replace the scene by explicit object dicts (as ``reset(options={"objects": ...})`` takes them)."""
        self.set_boxes(boxes_from_dicts(objects, self.config))

    def set_boxes(self, boxes: list[Box]):
        self.boxes = list(boxes)
        self._refresh_object_list(0)
        self.update()

    def move(self, index: int, x: float | None = None, y: float | None = None, yaw: float | None = None):
        """Move object ``index`` (0 = target) to a new pose (m, rad); unspecified values are kept."""
        old = self.boxes[index]
        self.boxes[index] = old.moved(old.x if x is None else x, old.y if y is None else y,
                                      old.yaw if yaw is None else yaw)
        self.update()

    def add_obstacle(self, x: float = 0.0, y: float = 0.15, yaw: float = 0.0,
                     half_extents: tuple = (0.02, 0.015, 0.01)) -> int:
        """Add an obstacle and select it; returns its index."""
        self.boxes.append(Box(x, y, yaw, *half_extents))
        self._refresh_object_list(len(self.boxes) - 1)
        self.update()
        return len(self.boxes) - 1

    def remove_object(self, index: int):
        """Remove obstacle ``index`` (the target cannot be removed)."""
        if index == 0:
            raise ValueError("the target cannot be removed; move it instead")
        del self.boxes[index]
        self._refresh_object_list(0)
        self.update()

    # --- the computation --------------------------------------------------------------------
    def update(self) -> ExplorerResult:
        """Recompute V and both decisions for the current scene and settings (and redraw if displayed)."""
        if self._updating:
            return self.result
        heights, mask = heightmap_and_mask(self.boxes, self.config)
        v = visual_state(heights, mask)
        threshold = float(self.controls["threshold"].value)
        fraction = float(self.controls["window_fraction"].value)
        self.result = ExplorerResult(
            visual_state=v,
            es=decide(v, local=False, config=self.config, threshold=threshold),
            les=decide(v, local=True, config=self.config, threshold=threshold, window_fraction=fraction),
            threshold=threshold, window_fraction=fraction)
        if self._figure_output is not None:
            self._redraw()
        return self.result

    def _select(self, index: int):
        box = self.boxes[index]
        self._updating = True  # setting three sliders must not move the object three times
        try:
            self.controls["x"].value, self.controls["y"].value, self.controls["yaw"].value = (
                box.x, box.y, math.remainder(box.yaw, 2 * math.pi))
        finally:
            self._updating = False

    def _move_selected(self):
        if not self._updating:
            c = self.controls
            self.move(c["object"].value, c["x"].value, c["y"].value, c["yaw"].value)

    def _refresh_object_list(self, selected: int):
        self._updating = True
        try:
            options = [("target", 0)] + [(f"obstacle {i}", i) for i in range(1, len(self.boxes))]
            self.controls["object"].options = options
            self.controls["object"].value = selected
        finally:
            self._updating = False
        self._select(selected)

    # --- display ---------------------------------------------------------------------------------
    def figure(self):
        """The current state as a Figure: V, ES on the global map, LES on the local map."""
        r = self.result
        return global_vs_local_figure(r.visual_state, self.config, r.threshold, r.window_fraction)

    def _redraw(self):
        with self._figure_output:
            self._figure_output.clear_output(wait=True)
            fig = self.figure()
            display(fig)
            plt.close(fig)

    def widget(self):
        """The controls and the figure as one ipywidgets box (draws the figure once now)."""
        c = self.controls
        self._figure_output = w.Output()
        self._redraw()
        return w.VBox([
            w.HBox([c["seed"], c["threshold"], c["window_fraction"]]),
            w.HBox([c["object"], c["add"], c["remove"]]),
            w.HBox([c["x"], c["y"], c["yaw"]]),
            self._figure_output,
        ])
