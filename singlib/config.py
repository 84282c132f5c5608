"""Every constant of the simulated world, with its default, unit and source.

``source`` says where a default comes from: ``paper`` (the paper's text),
``code`` (the authors' released PyBullet code, see ``environment.md``) or
``ours`` (a decision singlib made where both are silent or where 2D differs).
``SingulationConfig.describe()`` prints the table.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

__version__ = "0.1.0"

FAST = os.environ.get("SINGLIB_FAST") == "1"
"""The one fast-mode flag (CI sets ``SINGLIB_FAST=1``): notebooks use small budgets, e.g.
``n_scenes = 12 if FAST else 200``, so that every notebook runs in seconds."""


def _const(default, unit: str, source: str, doc: str):
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc})


class DictConfig:
    """Mixin for the config dataclasses: to and from plain JSON-able dicts (tuples as lists).

    ``kind`` names the config in error messages.
    """

    kind = "config"

    def to_dict(self) -> dict:
        """The config as plain JSON-able values."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, values: dict):
        """Inverse of ``to_dict``; unknown keys raise ``ValueError``."""
        unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown {cls.kind} fields: {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


@dataclass(frozen=True)
class SingulationConfig(DictConfig):
    """The world, the push primitive and the episode, in SI units (m, s, kg, rad)."""

    # --- the table and the camera ------------------------------------------------
    workspace_size: float = _const(0.5, "m", "paper", "side of the square table; world origin at its centre")
    image_size: int = _const(128, "px", "paper", "side of the heightmap, mask and visual state")

    # --- scene distribution (SPEC 1); sizes are HALF-extents ----------------------
    half_length_range: tuple = _const((0.01, 0.03), "m", "code", "half-length ~ U(low, high)")
    half_width_min: float = _const(0.01, "m", "code", "half-width ~ U(half_width_min, half-length)")
    half_height_range: tuple = _const((0.005, 0.02), "m", "code", "half-height ~ U(low, high)")
    n_obstacles_range: tuple = _const((8, 13), "count", "paper", "number of obstacles, uniform, both ends included")
    prob_max_obstacles: float = _const(0.2, "probability", "code",
                                       "with this probability exactly the maximum number of obstacles")
    obstacle_gap_mean: float = _const(0.01, "m", "code", "mean of the exponential gap of an obstacle from the target")
    obstacle_gap_mean_spread: float = _const(0.1, "m", "code",
                                             "the gap's mean when the maximum count was drawn and the scene is hugged")
    target_radius_sigma: float = _const(0.5, "1", "code",
                                        "target radius = min(1, |N(0, sigma)|) x free distance along its direction")
    hug_probability: float = _const(0.5, "probability", "code", "probability that obstacles are pulled to the target")
    hug_force: float = _const(20.0, "N", "code", "force pulling each obstacle toward the target")
    hug_duration: float = _const(1.25, "s", "code", "how long the hug force acts (300 steps)")
    target_inset: float = _const(0.003, "m", "code",
                                 "obstacles entering the target footprint shrunk by this are removed")
    placement_clearance: float = _const(0.0005, "m", "ours",
                                        "initial gap kept between footprints when obstacles are placed")
    placement_step: float = _const(0.001, "m", "ours",
                                   "an overlapping obstacle slides outward along its ray in steps of this")
    max_scene_attempts: int = _const(200, "count", "ours", "scene redraws allowed before reset gives up")

    # --- physics -------------------------------------------------------------------
    object_mass: float = _const(1.0, "kg", "code", "mass of every box, whatever its size")
    gravity: float = _const(9.81, "m/s^2", "ours", "only sets the friction forces (code: 10)")
    table_friction: float = _const(0.5, "1", "code", "Coulomb coefficient object-table")
    shape_friction: float = _const(0.5, "1", "code",
                                   "per-shape coefficient; pairs multiply: object-object and finger-object 0.25")
    time_step: float = _const(1.0 / 240.0, "s", "code", "physics step")
    solver_iterations: int = _const(10, "count", "ours", "pymunk solver iterations per step")
    settle_speed: float = _const(0.001, "m/s", "code", "settled when every body is slower than this ...")
    settle_angular_speed: float = _const(0.1, "rad/s", "code", "... and turns slower than this")
    settle_timeout: float = _const(3.0, "s", "ours", "a settle gives up after this much simulated time")
    settle_check_every: int = _const(6, "steps", "ours", "how often the settle test looks at the velocities")

    # --- the push-target primitive (SPEC 3) -------------------------------------------
    finger_size: float = _const(0.015, "m", "code", "side of the square finger")
    patch_size: float = _const(0.017, "m", "code",
                               "free-space check size; the patch tested is a square of side patch_size * sqrt(2)")
    p1_search_step: float = _const(0.0025, "m", "code", "step of the walk back from the target (code: 2 px)")
    push_distance_range: tuple = _const((0.02, 0.10), "m", "code", "d = low + (a1 + 1) / 2 * (high - low)")
    push_speed: float = _const(0.3, "m/s", "code", "mean finger speed; the time law is quintic")
    p2_from: str = _const("target", "-", "code",
                          "'target': p2 = target centre + d u (code); 'p1': p2 = p1 + d u (paper)")

    # --- episode end (SPEC 4) ----------------------------------------------------------
    singulation_distance: float = _const(0.03, "m", "paper", "singulated when every obstacle is farther than this")
    max_steps: int = _const(15, "pushes", "code", "T_max; the paper never gives the number")

    # --- full state (SPEC 2) -------------------------------------------------------------
    full_state_radius: float = _const(0.16, "m", "code",
                                      "obstacles within this footprint distance enter the full state")
    max_objects: int = _const(14, "rows", "code", "rows of the full state (target + 13 obstacles)")
    edge_scale: float = _const(0.5, "m", "code", "edge distances are divided by this")

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "p2_from":
                continue
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                    raise ValueError(f"config field {f.name!r} must be finite numbers, got {value!r}")
            if isinstance(value, tuple) and (len(value) != 2 or not value[0] <= value[1]):
                raise ValueError(f"config field {f.name!r} must be a (low, high) pair with low <= high, "
                                 f"got {value!r}")
        positive = ["workspace_size", "image_size", "obstacle_gap_mean", "obstacle_gap_mean_spread", "object_mass",
                    "gravity", "time_step", "solver_iterations", "settle_speed", "settle_angular_speed",
                    "settle_timeout", "settle_check_every", "finger_size", "patch_size", "p1_search_step",
                    "push_speed", "max_steps", "max_objects", "edge_scale", "placement_step",
                    "max_scene_attempts", "target_radius_sigma"]
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"config field {name!r} must be > 0, got {getattr(self, name)!r}")
        non_negative = ["hug_force", "hug_duration", "target_inset", "placement_clearance", "table_friction",
                        "shape_friction", "singulation_distance", "full_state_radius"]
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ValueError(f"config field {name!r} must be >= 0, got {getattr(self, name)!r}")
        for name in ["prob_max_obstacles", "hug_probability"]:
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"config field {name!r} must be a probability in [0, 1], got {getattr(self, name)!r}")
        for name in ["half_length_range", "half_height_range", "push_distance_range"]:
            if getattr(self, name)[0] <= 0:
                raise ValueError(f"config field {name!r} must be positive, got {getattr(self, name)!r}")
        if not 0 < self.half_width_min <= self.half_length_range[1]:
            raise ValueError("config field 'half_width_min' must be in (0, max half-length], "
                             f"got {self.half_width_min!r}")
        if self.half_length_range[1] * 4 >= self.workspace_size:
            raise ValueError("config field 'half_length_range' is too large for the workspace")
        low, high = self.n_obstacles_range
        if low < 0 or int(low) != low or int(high) != high:
            raise ValueError(f"config field 'n_obstacles_range' must be non-negative integers, got {(low, high)!r}")
        if high + 1 > self.max_objects:
            raise ValueError(f"config field 'n_obstacles_range' allows {high} obstacles but max_objects is "
                             f"{self.max_objects}; max_objects must be at least the obstacle count + 1")
        for name in ["image_size", "solver_iterations", "settle_check_every", "max_steps", "max_objects",
                     "max_scene_attempts"]:
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"config field {name!r} must be an integer, got {getattr(self, name)!r}")
        if self.p2_from not in ("target", "p1"):
            raise ValueError(f"config field 'p2_from' must be 'target' or 'p1', got {self.p2_from!r}")

    # --- derived quantities ---------------------------------------------------------
    @property
    def half_workspace(self) -> float:
        """Half the table side (m): the table is [-half, half]^2."""
        return self.workspace_size / 2

    @property
    def pixel_size(self) -> float:
        """Side of one image pixel (m), 3.9 mm by default."""
        return self.workspace_size / self.image_size

    @classmethod
    def describe(cls) -> str:
        """A Markdown table of every field: name, default, unit, source, meaning."""
        rows = ["| field | default | unit | source | meaning |", "|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            m = f.metadata
            rows.append(f"| `{f.name}` | {f.default!r} | {m['unit']} | {m['source']} | {m['doc']} |")
        return "\n".join(rows)
