"""The interactive map explorer: move or add obstacles, tune the threshold and the window, watch ES and LES.

All the logic is in ``MapExplorer`` and works without a notebook kernel: set a
control's value (or click a button) and ``explorer.result`` is recomputed; the
unit tests drive it exactly so. ``explorer.widget()`` lays the controls and the
picture out with ipywidgets.

Why it answers fast and never contradicts itself:

* **One action, one update.** Every control change is one *action*. What an
  action sets off inside the kernel (a new seed refills the object list, which
  selects the target, which copies its pose into three sliders) does not
  recompute anything; the action recomputes ``result`` once at its end and
  redraws once (``explorer.redraws`` counts the redraws).
* **One figure, updated in place.** ``ExplorerFigure`` builds the three panels
  once; an update only changes its artists' data (images, candidate overlays,
  stars, arrows, the window, texts). Agg renders it and the PNG replaces the
  previous one in an ``ipywidgets.Image``, so the old picture stays on screen
  until the new one is there.
* **The kernel holds the truth.** The sliders send a value when the user lets
  go of them, never when the kernel sets them (``continuous_update=False``;
  with ``True`` a browser slider snaps a value set by the kernel to its step
  and sends the snapped value back, which moved objects and, arriving late,
  overwrote later values). Selecting an object copies its pose into the
  sliders without moving it. A slider value within half a step of the
  object's coordinate *is* that coordinate at the slider's resolution and
  does not move the object; use ``move()`` for finer placements.
"""

from __future__ import annotations

import functools
import math
from contextlib import contextmanager
from dataclasses import dataclass

import cv2
import ipywidgets as w
import numpy as np
import shapely
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Polygon, Rectangle

from .config import SingulationConfig
from .env import SingulationEnv
from .geometry import Box, box_corners, footprint_polygons
from .heuristics import DEFAULT_THRESHOLD, DEFAULT_WINDOW_FRACTION, EMPTY_WINDOW, HeuristicDecision, decide_both
from .observation import heightmap_and_mask, pixel_to_world, visual_state
from .plotting import table_extent
from .scene import boxes_from_dicts

POSE_SLIDERS = ("x", "y", "yaw")
NEW_OBSTACLE_HALF_EXTENTS = (0.02, 0.015, 0.01)
"""Half-extents (m) of an obstacle added with the "add obstacle" button: 4 x 3 x 2 cm, like the default target."""
NEW_OBSTACLE_GAP = 0.01
"""An added obstacle is placed at least this far (m) from every other footprint, when the table has such a spot."""
TARGET_NOT_REMOVABLE = ("The target cannot be removed (every scene needs one): choose an obstacle in the "
                        "'object' list first, or move the target with the x / y / yaw sliders.")
SLIDER_DECIMALS = 10
"""A browser slider's value is min + k * step in JavaScript floats (0.9099999999999999 for 0.91): the kernel
rounds what a slider sends to this many decimals, far below any step, so the numbers read as they are."""


@dataclass(frozen=True)
class ExplorerResult:
    """What the explorer shows: V, the ES and LES decisions, and the settings that produced them."""

    visual_state: np.ndarray
    es: HeuristicDecision
    les: HeuristicDecision
    threshold: float
    window_fraction: float


def describe(decision: HeuristicDecision) -> str:
    """One line with a decision's numbers as the figure prints them: direction, distance, candidates, fallbacks."""
    text = (f"theta {math.degrees(decision.theta):.1f} deg, d {100 * decision.distance:.1f} cm, "
            f"{len(decision.candidates)} candidates")
    return text + (f" ({', '.join(decision.fallbacks)})" if decision.fallbacks else "")


class ExplorerFigure:
    """The explorer's three panels, built once and then updated in place.

    (a) V with the selected object outlined, (b) ES on the global empty space
    map, (c) LES on the local map; on (b) and (c) the candidates (whitened
    pixels), p* (star), the push arrow from the target centroid o (red dot),
    and colour bars with the threshold marked. The maps are coloured here
    (viridis, 0 to 1) and shown as RGB images, the candidates painted in, so
    each panel is one image. The figure is not managed by pyplot: nothing shows
    it unless asked, and it is never closed and rebuilt.
    """

    CANDIDATE_WHITENING = 0.55
    """How far a candidate pixel's colour is moved toward white (0: not marked, 1: white)."""

    def __init__(self, config: SingulationConfig = SingulationConfig(), dpi: int = 80):
        self.config = config
        self.figure = Figure(figsize=(10.5, 3.7), dpi=dpi)
        FigureCanvasAgg(self.figure)
        axes = self.figure.subplots(1, 3, gridspec_kw={"left": 0.05, "right": 0.93, "bottom": 0.1, "top": 0.8,
                                                       "wspace": 0.35})
        self.axes = axes
        n = config.image_size
        extent = table_extent(config)
        titles = ("(a) visual state V", "(b) ES: global map", "(c) LES: local map")
        for ax, title in zip(axes, titles, strict=True):
            ax.set_title(title, fontsize=9)
            ax.set_xticks([-0.25, 0, 0.25])
            ax.set_yticks([-0.25, 0, 0.25])
            ax.tick_params(labelsize=7)
        self.v_image = axes[0].imshow(np.zeros((n, n, 3), np.uint8), extent=extent, interpolation="nearest")
        self.selected_outline = axes[0].add_patch(Polygon(np.zeros((4, 2)), closed=True, fill=False,
                                                          edgecolor="#ffbf00", linewidth=1.6))
        self.maps, self.stars, self.arrows, self.centroids, self.bars = [], [], [], [], []
        self._lut = (colormaps["viridis"](np.linspace(0, 1, 256))[:, :3] * 255).round().astype(np.uint8)
        self._gray = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)     # V: 0 black, 1 white
        scale = ScalarMappable(Normalize(0, 1), colormaps["viridis"])
        bar_labels = ("ESM (1 = emptiest pixel of the table)", "ESM / window max (1 = emptiest in the window)")
        for ax, bar_label in zip(axes[1:], bar_labels, strict=True):
            self.maps.append(ax.imshow(np.zeros((n, n, 3), np.uint8), extent=extent, interpolation="nearest"))
            self.stars.append(ax.plot([], [], marker="*", color="white", markersize=10, markeredgecolor="black",
                                      markeredgewidth=0.5, linestyle="none")[0])
            self.arrows.append(ax.annotate("", xy=(0, 0), xytext=(0, 0),
                                           arrowprops={"arrowstyle": "-|>", "color": "white", "lw": 1.8}))
            self.centroids.append(ax.plot([], [], marker="o", color="red", markersize=4, linestyle="none")[0])
            bar = self.figure.colorbar(scale, ax=ax, fraction=0.046, pad=0.03)
            bar.set_label(bar_label, fontsize=7)
            bar.ax.tick_params(labelsize=7)
            self.bars.append(bar.ax.axhline(DEFAULT_THRESHOLD, color="white", linewidth=1.5))
        self.window = axes[2].add_patch(Rectangle((0, 0), 0, 0, fill=False, edgecolor="white", linestyle="--",
                                                  linewidth=1))
        self.summary = self.figure.text(0.5, 0.95, "", ha="center", va="center", fontsize=8.5)
        self._background = self._renderer = None     # the static part, drawn once (see ``png``)

    def update(self, result: ExplorerResult, selected: Box | None = None):
        """Show ``result`` (and outline ``selected``), changing only the artists' data."""
        config = self.config
        self.v_image.set_data(self._gray[np.clip(np.rint(result.visual_state * 255), 0, 255).astype(np.intp)])
        if selected is not None:
            self.selected_outline.set_xy(selected.corners())
        self.selected_outline.set_visible(selected is not None)
        les = result.les
        # LES keeps window pixels above threshold x the window's maximum: shown relative to that maximum, its
        # candidates are the pixels above the threshold on the colour bar, as for ES.
        les_map = les.esm if EMPTY_WINDOW in les.fallbacks else les.local_map / float(les.local_map.max())
        for k, (decision, shown) in enumerate(((result.es, result.es.esm), (les, les_map))):
            rgb = self._lut[np.clip(np.rint(shown * 255), 0, 255).astype(np.intp)]
            rows, cols = decision.candidates[:, 0], decision.candidates[:, 1]
            rgb[rows, cols] += (self.CANDIDATE_WHITENING * (255 - rgb[rows, cols].astype(float))).astype(np.uint8)
            self.maps[k].set_data(rgb)
            if decision.best_pixel is None:
                self.stars[k].set_data([], [])
            else:
                p = pixel_to_world(np.array(decision.best_pixel, float), config)
                self.stars[k].set_data([p[0]], [p[1]])
            o = pixel_to_world(np.array(decision.centroid), config)
            tip = o + decision.distance * np.array([math.cos(decision.theta), math.sin(decision.theta)])
            self.arrows[k].xy = tuple(tip)
            self.arrows[k].set_position(tuple(o))
            self.centroids[k].set_data([o[0]], [o[1]])
        for bar in self.bars:
            bar.set_ydata([result.threshold] * 2)
        if les.window is not None and EMPTY_WINDOW not in les.fallbacks:
            r0, r1, c0, c1 = les.window
            s, half = config.pixel_size, config.half_workspace
            self.window.set_bounds(-half + c0 * s, half - r1 * s, (c1 - c0) * s, (r1 - r0) * s)
            self.window.set_visible(True)
        else:
            self.window.set_visible(False)
        self.summary.set_text(f"threshold {result.threshold:.2f}, window {result.window_fraction:.2f}\n"
                              f"ES: {describe(result.es)}    LES: {describe(les)}")

    def _images(self) -> list:
        return [self.v_image, *self.maps]

    def _dynamic(self) -> list[tuple]:
        """(container, artist) of everything ``update`` changes, in drawing order."""
        per_map = [a for k in range(2) for a in (self.maps[k], self.stars[k], self.arrows[k], self.centroids[k])]
        drawn = [(self.axes[0], self.v_image), (self.axes[0], self.selected_outline)]
        drawn += [(artist.axes, artist) for artist in per_map]
        drawn += [(self.axes[2], self.window)] + [(bar.axes, bar) for bar in self.bars]
        # Images cover the inner half of their axes' frame: draw the frames again on top of them.
        drawn += [(ax, spine) for ax in self.axes for spine in ax.spines.values()]
        return [*drawn, (self.figure, self.summary)]

    def render(self) -> np.ndarray:
        """Draw the current state into the canvas; returns its RGBA buffer (rows, cols, 4) uint8 (a view).

        Only the changing parts are drawn: the static rest (axes, ticks, colour bars, titles) is drawn once,
        with the changing artists hidden, kept as a background, and restored before each drawing. The three
        images are pasted into the buffer as pixels (scaled by OpenCV, nearest neighbour: Agg resampling
        them was the largest cost of an action), then the markers, arrows and frames are drawn by Agg.
        """
        canvas = self.figure.canvas
        renderer = canvas.get_renderer()
        if self._background is None or renderer is not self._renderer:
            dynamic = [artist for _, artist in self._dynamic()]
            visible = [artist.get_visible() for artist in dynamic]
            for artist in dynamic:
                artist.set_visible(False)
            canvas.draw()
            self._renderer, self._background = canvas.get_renderer(), canvas.copy_from_bbox(self.figure.bbox)
            for artist, was_visible in zip(dynamic, visible, strict=True):
                artist.set_visible(was_visible)
        else:
            canvas.restore_region(self._background)
        buffer = np.asarray(canvas.buffer_rgba())
        rows = buffer.shape[0]
        for image in self._images():
            x0, y0, x1, y1 = np.rint(image.axes.get_window_extent(renderer).extents).astype(int)
            pixels = cv2.resize(np.asarray(image.get_array()), (x1 - x0, y1 - y0), interpolation=cv2.INTER_NEAREST)
            buffer[rows - y1:rows - y0, x0:x1, :3] = pixels
            buffer[rows - y1:rows - y0, x0:x1, 3] = 255
        images = set(map(id, self._images()))
        for container, artist in self._dynamic():
            if id(artist) not in images:
                container.draw_artist(artist)
        return buffer

    def png(self) -> bytes:
        """The figure as PNG bytes (lossless: for still pictures)."""
        return _encode(self.render(), ".png", [cv2.IMWRITE_PNG_COMPRESSION, 1])

    def jpeg(self) -> bytes:
        """The figure as JPEG bytes, quality 95 without chroma subsampling (what the widget shows: several times
        faster to encode than PNG, docs/performance-history.md, "The map explorer")."""
        return _encode(self.render(), ".jpg", [cv2.IMWRITE_JPEG_QUALITY, 95,
                                               cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444])


def _encode(rgba: np.ndarray, extension: str, parameters: list) -> bytes:
    ok, encoded = cv2.imencode(extension, cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR), parameters)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode the explorer's figure as {extension}")
    return encoded.tobytes()


class MapExplorer:
    """A scene (boxes, target first) and the heuristic settings, with ipywidgets controls bound to them.

    Changing a control (seed, threshold, window fraction, the selected
    object's x / y / yaw, the buttons) is one action: it updates the scene,
    recomputes ``result`` once and, once the widget is displayed, redraws the
    figure once. Positions are metres; the scene is not simulated, only
    observed, so any placement on the table (even overlapping) can be explored.
    threshold, window_fraction: the starting heuristic settings (default: the
    heuristics' own defaults, ``singlib.heuristics.DEFAULT_THRESHOLD`` and
    ``DEFAULT_WINDOW_FRACTION``).
    """

    def __init__(self, seed: int = 0, config: SingulationConfig | None = None,
                 threshold: float = DEFAULT_THRESHOLD, window_fraction: float = DEFAULT_WINDOW_FRACTION):
        self.config = config or SingulationConfig()
        half = self.config.half_workspace
        self.boxes: list[Box] = []
        self.result: ExplorerResult | None = None
        self.redraws = 0
        """How many times the displayed figure was redrawn (once per action once the widget is shown)."""
        self._view: ExplorerFigure | None = None
        self._image: w.Image | None = None
        self._summary: w.HTML | None = None
        self._depth = 0          # nesting of actions: only the outermost one recomputes and redraws
        self._syncing = False    # the kernel is writing controls: their notifications are not user actions
        slider = {"continuous_update": False, "style": {"description_width": "85px"}}
        self.controls = {
            "seed": w.BoundedIntText(value=seed, min=0, max=2 ** 31 - 1, description="seed"),
            "threshold": w.FloatSlider(value=threshold, min=0.5, max=0.99, step=0.01, description="threshold",
                                       readout_format=".2f", **slider),
            "window_fraction": w.FloatSlider(value=window_fraction, min=0.05, max=1.0, step=0.05,
                                             description="LES window", readout_format=".2f", **slider),
            "object": w.Dropdown(options=[("target", 0)], value=0, description="object"),
            "x": w.FloatSlider(value=0.0, min=-half, max=half, step=0.001, description="x (m)",
                               readout_format=".3f", **slider),
            "y": w.FloatSlider(value=0.0, min=-half, max=half, step=0.001, description="y (m)",
                               readout_format=".3f", **slider),
            "yaw": w.FloatSlider(value=0.0, min=-math.pi, max=math.pi, step=0.01, description="yaw (rad)",
                                 readout_format=".2f", **slider),
            "add": w.Button(description="add obstacle"),
            "remove": w.Button(description="remove object", tooltip="remove the selected obstacle"),
            "message": w.Label(value=""),
        }
        c = self.controls
        c["seed"].observe(self._on_seed, names="value")
        for name in ("threshold", "window_fraction"):
            c[name].observe(self._on_setting, names="value")
        c["object"].observe(self._on_object, names="value")
        for name in POSE_SLIDERS:
            c[name].observe(functools.partial(self._on_pose_slider, name), names="value")
        c["add"].on_click(lambda button: self.add_obstacle())
        c["remove"].on_click(lambda button: self._on_remove_clicked())
        self.load_seed(seed)

    # --- one action, one update ---------------------------------------------------------------
    @contextmanager
    def _action(self):
        """Group everything done inside into one action: one recomputation and one redraw at the end."""
        if self._depth == 0:
            self.message = ""                 # the last button's message is about the scene before this action
        self._depth += 1
        try:
            yield
        except BaseException:
            self._depth -= 1
            raise
        self._depth -= 1
        if self._depth == 0:
            self._recompute()
            if self._image is not None:
                self._redraw()

    @contextmanager
    def _kernel_writes(self):
        """The kernel sets controls inside: their change notifications are echoes, not user actions."""
        previous, self._syncing = self._syncing, True
        try:
            yield
        finally:
            self._syncing = previous

    # --- control callbacks ------------------------------------------------------------------------
    def _on_seed(self, change):
        if not self._syncing:
            self.load_seed(change["new"])

    def _on_setting(self, change):
        if self._syncing:
            return
        with self._action(), self._kernel_writes():   # the settings are read from the sliders when recomputing
            change["owner"].value = round(float(change["new"]), SLIDER_DECIMALS)

    def _on_object(self, change):
        if not self._syncing and change["new"] is not None:
            self.select(change["new"])

    def _on_pose_slider(self, name: str, change):
        if self._syncing:
            return
        value, index = round(float(change["new"]), SLIDER_DECIMALS), self.selected
        shown = self._pose_on_sliders(self.boxes[index])[name]
        if abs(value - shown) <= self.controls[name].step / 2 + 1e-12:
            return                             # the object's own coordinate at the slider's resolution
        self.move(index, **{name: value})

    # --- the scene ------------------------------------------------------------------------
    @property
    def selected(self) -> int:
        """Index of the selected object (0 = the target)."""
        return int(self.controls["object"].value)

    def load_seed(self, seed: int):
        """Replace the scene by the random scene of ``seed`` (as ``env.reset(seed=seed)`` draws it)."""
        env = SingulationEnv(self.config)
        env.reset(seed=int(seed))
        with self._action():
            with self._kernel_writes():
                self.controls["seed"].value = int(seed)
            self.set_boxes(env.sim.boxes())

    def set_objects(self, objects: list[dict]):
        """Replace the scene by explicit object dicts (as ``reset(options={"objects": ...})`` takes them)."""
        self.set_boxes(boxes_from_dicts(objects, self.config))

    def set_boxes(self, boxes: list[Box]):
        """Replace the scene by these boxes (target first) and select the target."""
        if not boxes:
            raise ValueError("a scene needs at least the target")
        with self._action():
            self.boxes = list(boxes)
            self._refresh_object_list(0)

    def select(self, index: int):
        """Select object ``index`` for the pose sliders; the object does not move."""
        if not 0 <= index < len(self.boxes):
            raise ValueError(f"no object {index}: the scene has objects 0..{len(self.boxes) - 1}")
        with self._action(), self._kernel_writes():
            self.controls["object"].value = index
            for name, value in self._pose_on_sliders(self.boxes[index]).items():
                self.controls[name].value = value

    def move(self, index: int, x: float | None = None, y: float | None = None, yaw: float | None = None):
        """Move object ``index`` (0 = target) to a new pose (m, rad); unspecified values are kept.

        The centre must stay on the table (|x|, |y| <= half the table's side).
        """
        half = self.config.half_workspace
        for name, value in (("x", x), ("y", y)):
            if value is not None and not abs(value) <= half:
                raise ValueError(f"{name} = {value!r} m is off the table: it must be within [-{half}, {half}] m")
        old = self.boxes[index]
        with self._action():
            self.boxes[index] = old.moved(old.x if x is None else x, old.y if y is None else y,
                                          old.yaw if yaw is None else yaw)
            if index == self.selected:
                with self._kernel_writes():
                    for name, value in self._pose_on_sliders(self.boxes[index]).items():
                        self.controls[name].value = value

    def add_obstacle(self, x: float | None = None, y: float | None = None, yaw: float = 0.0,
                     half_extents: tuple = NEW_OBSTACLE_HALF_EXTENTS) -> int:
        """Add an obstacle and select it; returns its index.

        x, y: its centre (m); by default the free spot nearest the target (``free_spot_near_target``), so that
        each click adds a visible obstacle next to the target instead of piling them up in one place.
        """
        if x is None or y is None:
            x, y = self.free_spot_near_target(half_extents, yaw)
        with self._action():
            self.boxes.append(Box(float(x), float(y), float(yaw), *half_extents))
            self._refresh_object_list(len(self.boxes) - 1)
            self.message = f"added obstacle {len(self.boxes) - 1} at x {x:.3f} m, y {y:.3f} m"
        return len(self.boxes) - 1

    def free_spot_near_target(self, half_extents: tuple = NEW_OBSTACLE_HALF_EXTENTS,
                              yaw: float = 0.0) -> tuple[float, float]:
        """The centre (x, y) in m of a new box of ``half_extents`` nearest the target, on the table, whose
        footprint keeps ``NEW_OBSTACLE_GAP`` from every other one.

        Candidates lie on rings around the target (radii growing by 1 cm, 24 directions each, starting at +x);
        the first free one is returned. With no free spot (a packed table), the ring point farthest from
        every footprint is returned.
        """
        target = self.boxes[0]
        half = self.config.half_workspace
        reach = math.hypot(half_extents[0], half_extents[1])
        radii = np.arange(0.04, 2 * half, 0.01)
        angles = np.linspace(0, 2 * math.pi, 24, endpoint=False)
        # Every candidate, nearest ring first: (ring, direction) in row-major order.
        x = (target.x + radii[:, None] * np.cos(angles)[None, :]).ravel()
        y = (target.y + radii[:, None] * np.sin(angles)[None, :]).ravel()
        on_table = (np.abs(x) <= half - reach) & (np.abs(y) <= half - reach)   # the whole footprint
        x, y = x[on_table], y[on_table]
        if len(x) == 0:
            return (round(target.x, 3), round(target.y, 3))
        corners = box_corners(np.column_stack([x, y, np.full(len(x), yaw)]),
                              np.tile(np.array(half_extents[:2], float), (len(x), 1)))
        occupied = shapely.union_all(footprint_polygons(self.boxes))
        gaps = shapely.distance(shapely.polygons(corners), occupied)
        free = np.flatnonzero(gaps >= NEW_OBSTACLE_GAP)
        chosen = free[0] if len(free) else int(np.argmax(gaps))
        return (round(float(x[chosen]), 3), round(float(y[chosen]), 3))

    def remove_object(self, index: int):
        """Remove obstacle ``index`` (the target cannot be removed) and select the target."""
        if index == 0:
            raise ValueError("the target cannot be removed; move it instead")
        with self._action():
            del self.boxes[index]
            self._refresh_object_list(0)
            self.message = f"removed obstacle {index}; the target is selected"

    def _on_remove_clicked(self):
        """The "remove object" button: removes the selected obstacle, or says in the widget why it cannot."""
        if self.selected == 0:
            self.message = TARGET_NOT_REMOVABLE       # nothing changes in the scene: no recomputation, no redraw
        else:
            self.remove_object(self.selected)

    @property
    def message(self) -> str:
        """The line under the controls that says what the last button did (or why it did nothing)."""
        return self.controls["message"].value

    @message.setter
    def message(self, text: str):
        self.controls["message"].value = text

    def _refresh_object_list(self, selected: int):
        with self._kernel_writes():
            options = [("target", 0)] + [(f"obstacle {i}", i) for i in range(1, len(self.boxes))]
            self.controls["object"].options = options
        self.select(selected)

    def _pose_on_sliders(self, box: Box) -> dict[str, float]:
        """The pose as the sliders hold it: x, y (m) and yaw wrapped to [-pi, pi] (rad)."""
        return {"x": box.x, "y": box.y, "yaw": math.remainder(box.yaw, 2 * math.pi)}

    # --- the computation --------------------------------------------------------------------
    def update(self) -> ExplorerResult:
        """Recompute V and both decisions now (and redraw if displayed): one action."""
        with self._action():
            pass
        return self.result

    def _recompute(self):
        heights, mask = heightmap_and_mask(self.boxes, self.config)
        v = visual_state(heights, mask)
        threshold = float(self.controls["threshold"].value)
        fraction = float(self.controls["window_fraction"].value)
        es, les = decide_both(v, self.config, threshold=threshold, window_fraction=fraction)
        self.result = ExplorerResult(visual_state=v, es=es, les=les, threshold=threshold, window_fraction=fraction)

    # --- display ---------------------------------------------------------------------------------
    def figure(self) -> Figure:
        """The explorer's figure (one Figure, updated in place) showing the current result."""
        if self._view is None:
            self._view = ExplorerFigure(self.config)
        self._view.update(self.result, self.boxes[self.selected])
        return self._view.figure

    def png(self, summary: bool = True) -> bytes:
        """The current picture as PNG bytes (``IPython.display.Image`` shows it still).

        summary: draw the two lines of numbers above the panels. The widget shows them as text beside the
        picture instead (the browser draws text faster than Agg renders its glyphs: docs/performance-history.md,
        "The map explorer").
        """
        self.figure()
        self._view.summary.set_visible(summary)
        return self._view.png()

    def _redraw(self):
        self.figure()
        self._view.summary.set_visible(False)
        self._image.value = self._view.jpeg()
        self._summary.value = self._view.summary.get_text().replace("\n", "<br>")
        self.redraws += 1

    def widget(self) -> w.VBox:
        """The controls and the figure as one ipywidgets box (draws the figure once now)."""
        c = self.controls
        self._image = w.Image(format="jpeg", layout=w.Layout(width="auto", max_width="100%"))
        self._summary = w.HTML(layout=w.Layout(margin="0 0 0 60px"))
        self._redraw()
        return w.VBox([
            w.HBox([c["seed"], c["threshold"], c["window_fraction"]]),
            w.HBox([c["object"], c["add"], c["remove"]]),
            c["message"],
            w.HBox([c["x"], c["y"], c["yaw"]]),
            self._summary,
            self._image,
        ])
