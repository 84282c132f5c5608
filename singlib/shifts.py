"""Shifted worlds: named changes of the scene distribution and named sensing errors, ``NAME=LEVEL``.

Two kinds of shift (``SHIFTS``, each with its unit, valid range and the levels of the shift study):

* **scene** shifts change the distribution the scenes are drawn from, through fields of ``SingulationConfig``
  (``shifted_config``): more obstacles, smaller gaps, a smaller or larger target, taller obstacles, a target
  nearer the table's edge. The draws are made in the same order from the same seed, so a scene under
  ``target-size=1.5`` is the paper's scene with a larger target, wherever the change allows.
* **sensing** shifts corrupt what the robot sees and leave the physics alone: the config's ``sensing`` field
  holds them (``'flips=0.01'``, several joined by ``','``) and the env passes every observation through a
  ``Sensor`` before ``reset`` and ``step`` return it (``info`` and the observation alike). Every policy reads
  these views: ES and LES read ``visual_state``, the learned agents ``visual_state`` and ``edge_distances``,
  so the comparison is fair. The full state (the critic's privileged input), ``info["boxes"]``, the rewards and
  the episode's ending stay exact: they belong to the task, not to the camera.

A sensor's randomness comes from its own generator, made at ``reset`` from the env's generator without drawing
from it (``Generator.bit_generator.jumped``): the scenes are those of the unshifted world, and the same scene
seed gives the same corruption in any process. A camera offset is drawn once an episode (a calibration error);
pixel flips and height noise are fresh in every observation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .config import SingulationConfig
from .observation import OBSTACLE, TABLE, TARGET, visual_state

HEIGHT_DETECTION = 0.005
"""Height (m) above which a pixel of a noisy heightmap counts as an obstacle in V: half the lowest box (1 cm), so
without noise V is unchanged."""

NO_SENSING = "none"
"""The ``sensing`` value of the exact camera."""


@dataclass(frozen=True)
class Shift:
    """One named shift: ``NAME=LEVEL`` with LEVEL in [low, high] (``identity`` is the paper's world)."""

    name: str
    kind: str            # "scene" or "sensing"
    unit: str
    low: float
    high: float
    identity: float      # the level that changes nothing
    levels: tuple        # the levels of the shift study
    doc: str
    touches: str         # what it changes: config fields, or the views it corrupts
    integer: bool = False

    def check(self, level: float) -> float:
        """The level as a number, or ValueError (one line) naming the valid range."""
        if not (isinstance(level, (int, float)) and math.isfinite(level) and self.low <= level <= self.high):
            raise ValueError(f"shift {self.name}={level!r} is out of range; {self.name} takes {self.range_text()}"
                             f" ({self.unit})")
        if self.integer and level != int(level):
            raise ValueError(f"shift {self.name}={level!r} must be a whole number of {self.unit}; {self.name} "
                             f"takes {self.range_text()}")
        return float(level)

    def range_text(self) -> str:
        kind = "integers" if self.integer else "levels"
        return f"{kind} in [{self.low:g}, {self.high:g}]"


SHIFTS = {s.name: s for s in (
    Shift("obstacles", "scene", "x the count range", 0.5, 2.0, 1.0, (1.5, 2.0),
          "the obstacle count range (8, 13) and the forced maximum scaled by LEVEL, rounded; max_objects grows "
          "to fit (the critic's full state only)", "n_obstacles_range, max_objects"),
    Shift("gap", "scene", "x the gap mean", 0.1, 4.0, 1.0, (0.5, 0.25),
          "tighter clutter: the mean of each obstacle's exponential gap from the target (1 cm, and 10 cm for the "
          "spread scenes) scaled by LEVEL", "obstacle_gap_mean, obstacle_gap_mean_spread"),
    Shift("target-size", "scene", "x the footprint", 0.5, 2.0, 1.0, (0.6, 1.5),
          "the target's half-length and half-width scaled by LEVEL after they are drawn (its height unchanged)",
          "target_scale"),
    Shift("taller", "scene", "x the obstacle height", 0.25, 3.0, 1.0, (1.5, 2.0),
          "every obstacle's height scaled by LEVEL: more of them stand above the push height (half the target's "
          "height) and block the finger (about 89 % do at 1, 97 % at 1.5, all at 2)", "obstacle_height_scale"),
    Shift("margin", "scene", "x the margin", 0.0, 1.0, 1.0, (0.5, 0.25),
          "a smaller table margin: the free distance left between the drawn target and the table's border along "
          "its direction scaled by LEVEL (0: the target touches the border)", "target_margin_scale"),
    Shift("flips", "sensing", "probability a pixel", 0.0, 0.05, 0.0, (0.002, 0.01),
          "segmentation noise: each pixel of V takes one of the two other classes (chosen evenly) with probability "
          "LEVEL, fresh in every observation; target_mask follows V", "visual_state, target_mask"),
    Shift("target-erode", "sensing", "pixels", 0, 3, 0, (1, 2),
          "the target's mask eroded by LEVEL pixels (a square element): its rim is seen as obstacle, since it "
          "has height (at least one pixel of the target stays)", "target_mask, visual_state", integer=True),
    Shift("target-dilate", "sensing", "pixels", 0, 4, 0, (1, 2),
          "the target's mask dilated by LEVEL pixels (a square element), over table and obstacles alike",
          "target_mask, visual_state", integer=True),
    Shift("height-noise", "sensing", "mm", 0.0, 10.0, 0.0, (2.0, 3.0),
          f"Gaussian noise of standard deviation LEVEL on the heightmap, fresh in every observation; V is "
          f"segmented from it (obstacle where the noisy height exceeds {HEIGHT_DETECTION * 1000:g} mm and the "
          "pixel is not the target's)", "heightmap, visual_state"),
    Shift("camera-offset", "sensing", "pixels", 0, 8, 0, (2, 4),
          "the camera displaced by LEVEL pixels along one of the four image axes (drawn once an episode): "
          "heightmap, mask and V are shifted (the uncovered rim is table) and the edge distances are those of "
          "the target where the camera sees it", "heightmap, target_mask, visual_state, edge_distances",
          integer=True),
)}
"""Every shift by name."""


PAPER_WORLD = "paper"
"""The name of the unshifted world in the shift study's records."""


def study_worlds() -> list[str]:
    """The shift study's worlds in order: the paper's, then every shift at each of its study levels
    ('obstacles=1.5', 'obstacles=2', ...)."""
    return [PAPER_WORLD] + [shift_label(s, level) for s in SHIFTS.values() for level in s.levels]


def valid_shifts_text() -> str:
    """One line: every shift's name and valid range."""
    return "; ".join(f"{s.name}=LEVEL with LEVEL {s.range_text()} ({s.unit})" for s in SHIFTS.values())


def parse_shift(spec: str) -> tuple[Shift, float]:
    """'NAME=LEVEL' -> (the shift, the level); ValueError (one line naming every valid name and range) else."""
    name, sep, text = str(spec).strip().partition("=")
    name = name.strip()
    if name not in SHIFTS:
        raise ValueError(f"unknown shift {name!r} in {spec!r}; valid shifts: {valid_shifts_text()}")
    if not sep:
        raise ValueError(f"shift {spec!r} needs a level, NAME=LEVEL; {name} takes {SHIFTS[name].range_text()}")
    try:
        level = float(text)
    except ValueError:
        raise ValueError(f"shift {spec!r}: the level {text!r} is not a number; {name} takes "
                         f"{SHIFTS[name].range_text()}") from None
    return SHIFTS[name], SHIFTS[name].check(level)


def shift_label(shift: Shift, level: float) -> str:
    """'NAME=LEVEL' with the level written as short as it reads ('flips=0.01', 'camera-offset=2')."""
    return f"{shift.name}={int(level) if shift.integer else f'{level:g}'}"


# --- scene shifts: changes of the config -------------------------------------------------------------------------

def _scene_changes(shift: Shift, level: float, base: SingulationConfig) -> dict:
    if shift.name == "obstacles":
        low, high = (round(n * level) for n in base.n_obstacles_range)
        return {"n_obstacles_range": (low, high), "max_objects": max(base.max_objects, high + 1)}
    if shift.name == "gap":
        return {"obstacle_gap_mean": base.obstacle_gap_mean * level,
                "obstacle_gap_mean_spread": base.obstacle_gap_mean_spread * level}
    if shift.name == "target-size":
        return {"target_scale": base.target_scale * level}
    if shift.name == "taller":
        return {"obstacle_height_scale": base.obstacle_height_scale * level}
    if shift.name == "margin":
        return {"target_margin_scale": base.target_margin_scale * level}
    raise AssertionError(shift.name)


def shifted_config(specs, base: SingulationConfig | None = None) -> SingulationConfig:
    """The config of a shifted world: ``base`` (the paper's by default) changed by every 'NAME=LEVEL' of ``specs``
    (a string or a list of them; none: ``base``). A name may appear once. ValueError (one line) for a bad spec."""
    base = base or SingulationConfig()
    specs = [specs] if isinstance(specs, str) else list(specs or [])
    parsed = [parse_shift(spec) for spec in specs]
    names = [shift.name for shift, _ in parsed]
    if len(set(names)) != len(names):
        raise ValueError(f"a shift may be given once; got {specs}")
    changes, sensing = {}, [] if base.sensing == NO_SENSING else [base.sensing]
    for shift, level in parsed:
        if shift.kind == "scene":
            changes.update(_scene_changes(shift, level, base))
        elif level != shift.identity:
            sensing.append(shift_label(shift, level))
    return dataclasses.replace(base, **changes, sensing=",".join(sensing) or NO_SENSING)


def applied_shifts(config: SingulationConfig) -> list[str]:
    """The sensing errors of a config as 'NAME=LEVEL' strings, checked (ValueError for a bad one)."""
    if config.sensing == NO_SENSING:
        return []
    specs = [s for s in config.sensing.split(",") if s.strip()]
    for spec in specs:
        shift, _ = parse_shift(spec)
        if shift.kind != "sensing":
            raise ValueError(f"config field 'sensing' holds the scene shift {spec!r}; give scene shifts to "
                             "singlib.shifts.shifted_config (they change the scene fields)")
    return specs


# --- sensing shifts: the sensor ----------------------------------------------------------------------------------

def shift_image(image: np.ndarray, rows: int, cols: int, fill) -> np.ndarray:
    """``image`` moved by (rows, cols) pixels (down, right positive); the uncovered rim is ``fill``. Same shape."""
    n_rows, n_cols = image.shape
    out = np.full_like(image, fill)
    src_r, dst_r = (slice(0, n_rows - rows), slice(rows, n_rows)) if rows >= 0 else \
        (slice(-rows, n_rows), slice(0, n_rows + rows))
    src_c, dst_c = (slice(0, n_cols - cols), slice(cols, n_cols)) if cols >= 0 else \
        (slice(-cols, n_cols), slice(0, n_cols + cols))
    out[dst_r, dst_c] = image[src_r, src_c]
    return out


def _keep_target_visible(mask: np.ndarray, exact_mask: np.ndarray) -> np.ndarray:
    """A corrupted target mask, with the exact mask's pixel nearest its centroid put back if none is left (the
    heuristics and the agents need to see a target; losing it is another study)."""
    if mask.any() or not exact_mask.any():
        return mask
    rows, cols = np.nonzero(exact_mask)
    nearest = np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2)
    mask = mask.copy()
    mask[rows[nearest], cols[nearest]] = True
    return mask


AXIS_DIRECTIONS = ((0, 1), (0, -1), (1, 0), (-1, 0))
"""The camera offset's possible directions as (row, col) unit steps."""


class Sensor:
    """The camera of a shifted world: ``sensor(views)`` -> the views a policy sees (a new dict).

    views: the dict of ``singlib.observation.observe`` (heightmap, target_mask, visual_state, full_state,
    edge_distances). Made once an episode, at reset, from a generator of its own.
    """

    def __init__(self, specs: list[str], config: SingulationConfig, rng: np.random.Generator):
        self.config = config
        self.rng = rng
        self.levels = {shift.name: level for shift, level in map(parse_shift, specs)}
        self.offset = (0, 0)
        if self.levels.get("camera-offset"):
            step = AXIS_DIRECTIONS[int(rng.integers(len(AXIS_DIRECTIONS)))]
            k = int(self.levels["camera-offset"])
            self.offset = (step[0] * k, step[1] * k)

    def __call__(self, views: dict) -> dict:
        levels, rng = self.levels, self.rng
        heights, exact_mask = views["heightmap"], views["target_mask"]
        mask, edges = exact_mask, views["edge_distances"]
        if levels.get("height-noise"):
            noisy = heights + rng.normal(0.0, levels["height-noise"] / 1000, heights.shape).astype(np.float32)
            heights = np.maximum(noisy, 0, dtype=np.float32)
        erode, dilate = int(levels.get("target-erode", 0)), int(levels.get("target-dilate", 0))
        if erode:
            mask = ndimage.binary_erosion(mask, np.ones((2 * erode + 1,) * 2, bool))
        if dilate:
            mask = ndimage.binary_dilation(mask, np.ones((2 * dilate + 1,) * 2, bool))
        mask = _keep_target_visible(mask, exact_mask)
        if levels.get("height-noise"):       # V segmented from the noisy heights
            v = visual_state(np.where(heights > HEIGHT_DETECTION, heights, 0), mask)
        else:                                # an eroded rim has height: it is seen as an obstacle
            v = visual_state(heights, mask)
        if levels.get("flips"):
            flip = rng.random(v.shape) < levels["flips"]
            other = rng.integers(1, 3, v.shape)           # code + 1 or + 2 (mod 3): one of the other two, evenly
            codes = np.rint(v * 2).astype(np.int64)
            codes = np.where(flip, (codes + other) % 3, codes)
            v = np.array([TABLE, TARGET, OBSTACLE], np.float32)[codes]
            mask = _keep_target_visible(codes == 1, exact_mask)
            v[mask] = TARGET
        rows, cols = self.offset
        if rows or cols:
            heights = shift_image(heights, rows, cols, 0)
            shifted = shift_image(mask, rows, cols, False)
            v = shift_image(v, rows, cols, TABLE)
            if mask.any() and not shifted.any():   # the target left the picture: its nearest pixel stays in it
                r, c = np.nonzero(mask)
                n = mask.shape[0]
                r, c = int(np.clip(round(r.mean()) + rows, 0, n - 1)), int(np.clip(round(c.mean()) + cols, 0, n - 1))
                shifted[r, c], v[r, c] = True, TARGET
            mask = shifted
            # The camera sees the target displaced by (dx, dy) = (cols, -rows) pixels in the world.
            dx, dy = cols * self.config.pixel_size, -rows * self.config.pixel_size
            scale = self.config.edge_scale
            edges = (edges + np.array([-dx, dx, -dy, dy]) / scale).astype(np.float32)
        return {**views, "heightmap": heights.astype(np.float32), "target_mask": mask,
                "visual_state": v.astype(np.float32), "edge_distances": edges}


def exact_sensor(views: dict) -> dict:
    """The paper's camera: the views unchanged."""
    return views


def make_sensor(config: SingulationConfig, rng: np.random.Generator):
    """The sensor of an episode: ``exact_sensor`` for ``sensing='none'``, else a ``Sensor`` whose generator is
    made from ``rng`` without drawing from it (a jump of its bit generator), so the scenes are unchanged."""
    specs = applied_shifts(config)
    if not specs:
        return exact_sensor
    return Sensor(specs, config, np.random.Generator(rng.bit_generator.jumped()))


def describe_shifts() -> str:
    """A Markdown table of every shift: name, kind, valid levels, the study's levels, what it changes."""
    rows = ["| shift | kind | levels (unit) | the paper's world | study levels | what it changes | touches |",
            "|---|---|---|---|---|---|---|"]
    for s in SHIFTS.values():
        study = ", ".join(f"{v:g}" for v in s.levels)
        rows.append(f"| `{s.name}` | {s.kind} | [{s.low:g}, {s.high:g}] ({s.unit}) | {s.identity:g} | {study} | "
                    f"{s.doc} | {s.touches} |")
    return "\n".join(rows)
