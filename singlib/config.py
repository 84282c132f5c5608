"""Every constant and default of singlib, one config dataclass per stage, each field once with its unit and source.

| stage | config |
|---|---|
| the world, the push, the episode | ``SingulationConfig`` |
| the heuristics (ES, LES) | ``HeuristicsConfig`` |
| the offline dataset | ``DatasetConfig`` |
| the autoencoder | ``AutoencoderConfig`` |
| one DDPG agent | ``DDPGConfig`` |
| the whole reproduction | ``ReproductionConfig`` (with the named schedules ``PRESETS``) |

``source`` says where a default comes from: ``paper`` (the paper's text),
``code`` (the authors' released PyBullet code, see ``environment.md``) or
``ours`` (a decision singlib made where both are silent or where 2D differs).
``describe()`` prints a config's table; ``singlib config`` prints them all, and the
``singlib`` command derives its options from these fields (``singlib.cli``).

Every field declares the values it takes, once: a number its ``Range`` (bounds, integer or not, finite always),
a string its choices or its format, a tuple its length (a (low, high) pair, no value twice). ``field_problem``
applies the declaration, to every field when a config is made (``DictConfig.check_fields``) and to every option
the ``singlib`` command derives from a field, before any work starts; hand-written code is left only for the
rules between fields (``check_rules``). A count that costs memory carries the bytes one unit costs
(``Range.bytes_each``, measured), so ``check_memory`` refuses a count the machine cannot hold.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
from dataclasses import dataclass, field
from typing import NamedTuple

__version__ = "0.1.0"

FAST = os.environ.get("SINGLIB_FAST") == "1"
"""The one fast-mode flag (CI sets ``SINGLIB_FAST=1``): notebooks use small budgets, e.g.
``n_scenes = 12 if FAST else 200``, so that every notebook runs in seconds."""


@dataclass(frozen=True)
class Range:
    """The valid values of a numeric config field: finite, ``low <= v`` (``low < v`` if ``low_open``),
    ``v <= high`` (``v < high`` if ``high_open``), a whole number if ``integer``, a multiple of ``multiple_of``
    if set. ``bytes_each``: memory one unit of the count costs (bytes), for ``check_memory``; ``why`` says how the
    bounds were chosen."""

    low: float | None = None
    high: float | None = None
    integer: bool = False
    low_open: bool = False
    high_open: bool = False
    multiple_of: int = 0
    bytes_each: int = 0
    why: str = ""

    def describe(self) -> str:
        """E.g. "an integer >= 1 and <= 100000", "a finite number > 0 and <= 1"."""
        def show(bound) -> str:
            return str(int(bound)) if float(bound).is_integer() else f"{bound:g}"

        parts = ["an integer" if self.integer else "a finite number"]
        if self.multiple_of:
            parts = [f"a multiple of {self.multiple_of}"]
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {show(self.low)}")
        if self.high is not None:
            parts.append(f"{'and ' if self.low is not None else ''}{'<' if self.high_open else '<='} "
                         f"{show(self.high)}")
        return " ".join(parts)

    def problem(self, value) -> str | None:
        """None if ``value`` is valid, else what is wrong, e.g. "must be an integer >= 1, got 0"."""
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        ok = ok and not ((self.integer or self.multiple_of) and int(value) != value)
        ok = ok and not (self.multiple_of and value % self.multiple_of)
        ok = ok and not (self.low is not None and (value <= self.low if self.low_open else value < self.low))
        ok = ok and not (self.high is not None and (value >= self.high if self.high_open else value > self.high))
        return None if ok else f"must be {self.describe()}, got {value!r}"


COUNT_LIMIT_WHY = "a sanity bound; the memory check (check_memory) is the real limit"
POSITIVE = Range(0, low_open=True)
NON_NEGATIVE = Range(0)
FRACTION = Range(0, 1)
"""A probability or a fraction, both ends included."""
POSITIVE_INTEGER = Range(1, integer=True)
COUNT = Range(0, integer=True)


def _const(default, unit: str, source: str, doc: str, choices: tuple | None = None, valid: Range | None = None,
           length: int | None = None, pair: bool = False, distinct: bool = False, problem=None):
    """A config field: its default, unit, source (paper / code / ours) and meaning, and what values it takes:

    choices: a string's allowed values. valid: a number's ``Range`` (for a tuple, every element's). length: a
    tuple's exact number of elements (else at least one). pair: a (low, high) tuple with low <= high. distinct: no
    element twice. problem: ``problem(value) -> str | None``, what is wrong with a string of a format of its own.
    ``DictConfig.check_fields`` applies them all when a config is made; the ``singlib`` command reads the same
    declaration for its options (``singlib.cli.add_config_options``)."""
    return field(default=default, metadata={"unit": unit, "source": source, "doc": doc, "choices": choices,
                                            "valid": valid, "length": 2 if pair else length, "pair": pair,
                                            "distinct": distinct, "problem": problem})


def field_problem(config_field: dataclasses.Field, value) -> str | None:
    """None if ``value`` is one the field declares valid (its type, choices, ``Range``, tuple shape), else what is
    wrong, e.g. "must be an integer >= 1, got 0"."""
    meta, default = config_field.metadata, config_field.default
    if isinstance(default, bool):
        return None if isinstance(value, bool) else f"must be True or False, got {value!r}"
    if isinstance(default, str):
        if not isinstance(value, str):
            return f"must be a string, got {value!r}"
        if meta["choices"] and value not in meta["choices"]:
            return f"must be one of {', '.join(map(repr, meta['choices']))}, got {value!r}"
        return meta["problem"](value) if meta["problem"] else None
    if isinstance(default, tuple):
        length = meta["length"]
        shape = "a (low, high) pair" if meta["pair"] else f"{length} values" if length else "one value or more"
        if not isinstance(value, (tuple, list)) or len(value) != (length or max(1, len(value))):
            return f"must be {shape}, each {meta['valid'].describe()}, got {value!r}"
        if any(meta["valid"].problem(element) for element in value):
            return f"must be {shape}, each {meta['valid'].describe()}, got {value!r}"
        if meta["pair"] and not value[0] <= value[1]:
            return f"must be a (low, high) pair with low <= high, got {value!r}"
        if meta["distinct"] and len(set(value)) != len(value):
            return f"must name each value once, got {list(value)!r}"
        return None
    return meta["valid"].problem(value) if meta["valid"] else None


def available_memory() -> int | None:
    """Bytes of memory a new allocation can get now (Linux: MemAvailable), the physical memory elsewhere
    (POSIX), None where unknown."""
    try:
        with open("/proc/meminfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def check_memory(what: str, count: int, bytes_each: int) -> None:
    """ValueError (one line) if ``count`` units of ``bytes_each`` bytes do not fit in the available memory."""
    need, have = count * bytes_each, available_memory()
    if bytes_each and have is not None and need > have:
        raise ValueError(f"{what} {count} needs about {need / 1e9:.1f} GB of memory ({bytes_each} bytes each), "
                         f"this machine has {have / 1e9:.1f} GB available: use fewer")


class DictConfig:
    """Mixin for the config dataclasses: to and from plain JSON-able dicts (tuples as lists).

    ``kind`` names the config in error messages.
    """

    kind = "config"

    def __post_init__(self):
        self.check_fields()
        self.check_rules()

    def check_fields(self) -> None:
        """ValueError naming the first field whose value its declaration refuses (``field_problem``)."""
        for config_field in dataclasses.fields(self):
            if problem := field_problem(config_field, getattr(self, config_field.name)):
                raise ValueError(f"{self.kind}: {config_field.name} {problem}")

    def check_rules(self) -> None:
        """ValueError if the fields, each valid, cannot go together; the rules between fields of a config class
        (none here). Runs after ``check_fields``, so a rule can trust every field's own range."""

    @classmethod
    def field_range(cls, name: str) -> Range | None:
        """The valid range of field ``name`` (None if it has none)."""
        return {f.name: f.metadata.get("valid") for f in dataclasses.fields(cls)}[name]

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

    @classmethod
    def describe(cls) -> str:
        """A Markdown table of every field: name, default, unit, source, meaning."""
        rows = ["| field | default | unit | source | meaning |", "|---|---|---|---|---|"]
        for f in dataclasses.fields(cls):
            m = f.metadata
            doc = f"{m['doc'].rstrip('.')}. Valid: {m['valid'].describe()}." if m.get("valid") else m["doc"]
            rows.append(f"| `{f.name}` | {f.default!r} | {m['unit']} | {m['source']} | {doc} |")
        return "\n".join(rows)


@dataclass(frozen=True)
class SingulationConfig(DictConfig):
    """The world, the push primitive and the episode, in SI units (m, s, kg, rad)."""

    kind = "world config"

    # --- the table and the camera ------------------------------------------------
    workspace_size: float = _const(0.5, "m", "paper", "side of the square table; world origin at its centre",
                                   valid=POSITIVE)
    image_size: int = _const(128, "px", "paper", "side of the heightmap, mask and visual state", valid=POSITIVE_INTEGER)

    # --- scene distribution (environment.md, "Starting state"); sizes are HALF-extents
    half_length_range: tuple = _const((0.01, 0.03), "m", "code", "half-length ~ U(low, high)",
                                      valid=POSITIVE, pair=True)
    half_width_min: float = _const(0.01, "m", "code", "half-width ~ U(half_width_min, half-length)", valid=POSITIVE)
    half_height_range: tuple = _const((0.005, 0.02), "m", "code", "half-height ~ U(low, high)",
                                      valid=POSITIVE, pair=True)
    n_obstacles_range: tuple = _const((8, 13), "count", "paper", "number of obstacles, uniform, both ends included",
                                      valid=COUNT, pair=True)
    prob_max_obstacles: float = _const(0.2, "probability", "code",
                                       "with this probability exactly the maximum number of obstacles", valid=FRACTION)
    obstacle_gap_mean: float = _const(0.01, "m", "code", "mean of the exponential gap of an obstacle from the target",
                                      valid=POSITIVE)
    obstacle_gap_mean_spread: float = _const(0.1, "m", "code",
                                             "the gap's mean when the maximum count was drawn and the scene is hugged",
                                             valid=POSITIVE)
    target_radius_sigma: float = _const(0.5, "1", "code",
                                        "target radius = min(1, |N(0, sigma)|) x free distance along its direction",
                                        valid=POSITIVE)
    hug_probability: float = _const(0.5, "probability", "code", "probability that obstacles are pulled to the target",
                                    valid=FRACTION)
    hug_force: float = _const(20.0, "N", "code", "force pulling each obstacle toward the target", valid=NON_NEGATIVE)
    hug_duration: float = _const(1.25, "s", "code", "how long the hug force acts (300 steps)", valid=NON_NEGATIVE)
    target_inset: float = _const(0.003, "m", "code",
                                 "obstacles entering the target footprint shrunk by this are removed",
                                 valid=NON_NEGATIVE)
    placement_clearance: float = _const(0.0005, "m", "ours",
                                        "initial gap kept between footprints when obstacles are placed",
                                        valid=NON_NEGATIVE)
    placement_step: float = _const(0.001, "m", "ours",
                                   "an overlapping obstacle slides outward along its ray in steps of this",
                                   valid=POSITIVE)
    max_scene_attempts: int = _const(200, "count", "ours", "scene redraws allowed before reset gives up",
                                     valid=POSITIVE_INTEGER)

    # --- physics -------------------------------------------------------------------
    object_mass: float = _const(1.0, "kg", "code", "mass of every box, whatever its size", valid=POSITIVE)
    gravity: float = _const(9.81, "m/s^2", "ours", "only sets the friction forces (code: 10)", valid=POSITIVE)
    table_friction: float = _const(0.5, "1", "code", "Coulomb coefficient object-table", valid=NON_NEGATIVE)
    shape_friction: float = _const(0.5, "1", "code",
                                   "per-shape coefficient; pairs multiply: object-object and finger-object 0.25",
                                   valid=NON_NEGATIVE)
    time_step: float = _const(1.0 / 240.0, "s", "code", "physics step", valid=POSITIVE)
    solver_iterations: int = _const(10, "count", "ours", "pymunk solver iterations per step", valid=POSITIVE_INTEGER)
    settle_speed: float = _const(0.001, "m/s", "code", "settled when every body is slower than this ...",
                                 valid=POSITIVE)
    settle_angular_speed: float = _const(0.1, "rad/s", "code", "... and turns slower than this", valid=POSITIVE)
    settle_timeout: float = _const(3.0, "s", "ours", "a settle gives up after this much simulated time", valid=POSITIVE)
    settle_check_every: int = _const(6, "steps", "ours", "how often the settle test looks at the velocities",
                                     valid=POSITIVE_INTEGER)
    settle_overlap: float = _const(0.001, "m", "ours",
                                   "a settle also waits (within settle_timeout) until no two footprints overlap "
                                   "by more than this: the solver separates still boxes slowly", valid=NON_NEGATIVE)

    # --- the push-target primitive (the paper's section III-C; environment.md, "Action space")
    finger_size: float = _const(0.015, "m", "code", "side of the square finger", valid=POSITIVE)
    patch_size: float = _const(0.017, "m", "code",
                               "free-space check size; the patch tested is a square of side patch_size * sqrt(2)",
                               valid=POSITIVE)
    p1_search_step: float = _const(0.0025, "m", "code", "step of the walk back from the target (code: 2 px)",
                                   valid=POSITIVE)
    push_distance_range: tuple = _const((0.02, 0.10), "m", "code", "d = low + (a1 + 1) / 2 * (high - low)",
                                        valid=POSITIVE, pair=True)
    push_speed: float = _const(0.3, "m/s", "code", "mean finger speed; the time law is quintic", valid=POSITIVE)
    p2_from: str = _const("target", "-", "code",
                          "'target': p2 = target centre + d u (code); 'p1': p2 = p1 + d u (paper)",
                          choices=("target", "p1"))

    # --- episode end (the paper's section IV-B, "Terminal states"; environment.md, "Episode end")
    singulation_distance: float = _const(0.03, "m", "paper", "singulated when every obstacle is farther than this",
                                         valid=NON_NEGATIVE)
    max_steps: int = _const(15, "pushes", "code", "T_max; the paper never gives the number", valid=POSITIVE_INTEGER)

    # --- full state (environment.md, "Observation space") ------------------------------------
    full_state_radius: float = _const(0.16, "m", "code",
                                      "obstacles within this footprint distance enter the full state",
                                      valid=NON_NEGATIVE)
    max_objects: int = _const(14, "rows", "code", "rows of the full state (target + 13 obstacles)",
                              valid=POSITIVE_INTEGER)
    edge_scale: float = _const(0.5, "m", "code", "edge distances are divided by this", valid=POSITIVE)

    # --- shifted worlds (singlib.shifts; environment.md, "Shifted worlds"): the paper's world is the default --
    target_scale: float = _const(1.0, "x", "ours", "the drawn target's half-length and half-width are scaled by this",
                                 valid=POSITIVE)
    obstacle_height_scale: float = _const(1.0, "x", "ours", "every drawn obstacle's height is scaled by this",
                                          valid=POSITIVE)
    target_margin_scale: float = _const(1.0, "x", "ours",
                                        "the free distance between the drawn target and the table's border is "
                                        "scaled by this (0: at the border)", valid=FRACTION)
    sensing: str = _const("none", "-", "ours",
                          "sensing errors 'NAME=LEVEL' of singlib.shifts joined by ',' (the physics unchanged); "
                          "'none': the exact views")

    def check_rules(self):
        """The sizes must fit together: a half-width no larger than the largest half-length, a box much smaller
        than the table, a full state with a row for the target and each obstacle."""
        if self.half_width_min > self.half_length_range[1]:
            raise ValueError(f"{self.kind}: half_width_min {self.half_width_min!r} is larger than the largest "
                             f"half-length {self.half_length_range[1]!r}; half-width ~ U(half_width_min, half-length)")
        if self.half_length_range[1] * 4 >= self.workspace_size:
            raise ValueError(f"{self.kind}: half_length_range {self.half_length_range!r} is too large for the "
                             f"workspace: 4 x {self.half_length_range[1]!r} must be < workspace_size "
                             f"{self.workspace_size!r}")
        if self.n_obstacles_range[1] + 1 > self.max_objects:
            raise ValueError(f"{self.kind}: n_obstacles_range allows {self.n_obstacles_range[1]} obstacles but "
                             f"max_objects is {self.max_objects}; max_objects must be at least the obstacle count + 1")

    # --- derived quantities ---------------------------------------------------------
    @property
    def half_workspace(self) -> float:
        """Half the table side (m): the table is [-half, half]^2."""
        return self.workspace_size / 2

    @property
    def pixel_size(self) -> float:
        """Side of one image pixel (m), 3.9 mm by default."""
        return self.workspace_size / self.image_size


def _explicit_class_weights(spec: str) -> list[float] | None:
    """The 3 weights of a 'a,b,c' string of positive numbers, else None."""
    try:
        weights = [float(w) for w in spec.split(",")]
    except (AttributeError, ValueError):
        return None
    return weights if len(weights) == 3 and all(math.isfinite(w) and w > 0 for w in weights) else None


def class_weighting_problem(spec: str) -> str | None:
    """None if ``spec`` is a class weighting (a name, or three positive numbers 'a,b,c'), else what is wrong."""
    if spec in ("inverse_sqrt_frequency", "none") or _explicit_class_weights(spec) is not None:
        return None
    return (f"must be 'inverse_sqrt_frequency', 'none' or three positive numbers 'w_table,w_target,w_obstacle', "
            f"got {spec!r}")


def parse_class_weights(spec: str):
    """None for the named class weightings, else the 3 explicit weights of a 'a,b,c' string; ValueError if bad."""
    if problem := class_weighting_problem(spec):
        raise ValueError(f"class_weighting {problem}")
    return None if spec in ("inverse_sqrt_frequency", "none") else _explicit_class_weights(spec)


@dataclass(frozen=True)
class HeuristicsConfig(DictConfig):
    """The two heuristics of the paper's section IV: ES on the global empty space map, LES on a local window."""

    kind = "heuristics config"

    threshold: float = _const(0.9, "1", "paper",
                              "ES keeps the pixels with ESM > threshold (the top 10 %); LES those of its window above "
                              "threshold x the window's maximum", valid=Range(0, 1, high_open=True))
    window_fraction: float = _const(0.25, "fraction", "paper",
                                    "LES window area / table area: a square of side image_size * sqrt(fraction)",
                                    valid=Range(0, 1, low_open=True))


SEED_RANGE = Range(0, 2 ** 63 - 1, integer=True, why="numpy seeds are non-negative; torch's are 64-bit")
WORKERS_RANGE = Range(1, 1024, integer=True, why="a sanity bound; more than the cores are capped to the cores "
                                                 "with a note (singlib.processes.cap_workers)")
TRANSITION_BYTES = 20_000
"""Memory of one loaded transition (bytes): a 128 x 128 visual state (16 kB) and its full state, 1.2 states a
transition; measured on a collected dataset (``load_dataset``): 19 959 bytes."""
EPISODE_RECORD_BYTES = 2_000
"""Memory of one evaluation episode's record (bytes), measured: 1 975 on 40 ES episodes."""
SCENES_LIMIT = Range(1, 1_000_000, integer=True, bytes_each=EPISODE_RECORD_BYTES,
                     why="every episode's record stays in memory: 1 000 000 is ~2 GB, and days of CPU")
EPOCHS_RANGE = Range(1, 100_000, integer=True, why="a sanity bound (time, not memory)")
LEARNING_RATE_RANGE = Range(0, 1, low_open=True, why="Adam steps larger than 1 only diverge")


@dataclass(frozen=True)
class DatasetConfig(DictConfig):
    """The offline dataset of random pushes (the paper's section IV-B: 100 K transitions of random pushes)."""

    kind = "dataset config"

    transitions: int = _const(100_000, "transitions", "paper", "random-push transitions to collect",
                              valid=Range(1, 10_000_000, integer=True, bytes_each=TRANSITION_BYTES,
                                          why=COUNT_LIMIT_WHY))
    seed: int = _const(0, "-", "ours", "seeds every episode's scene and actions: the data depend on nothing else",
                       valid=SEED_RANGE)
    episodes_per_chunk: int = _const(100, "episodes", "ours", "episodes per chunk file (the unit of resume)",
                                     valid=Range(1, 10_000, integer=True,
                                                 why="a chunk is built in a worker's memory: ~16 states of 20 kB "
                                                     "an episode, 10 000 episodes ~3 GB"))
    workers: int = _const(2, "processes", "ours", "collection processes; the data do not depend on it",
                          valid=WORKERS_RANGE)


@dataclass(frozen=True)
class AutoencoderConfig(DictConfig):
    """Everything that defines an autoencoder and its training. Saved inside every model file."""

    kind = "autoencoder config"

    image_size: int = _const(128, "px", "paper",
        "Side of V (px). paper: 128. Must be a multiple of 16 (four stride-2 convolutions).",
        valid=Range(16, 1024, multiple_of=16,
                    why="memory grows with the square: 1024 px is 64 times the default"))
    channels: tuple = _const((16, 32, 64, 128), "channels", "code",
        "Output channels of the 4 encoder convolutions; the decoder mirrors them. code: 16-32-64-128.",
        valid=Range(1, 1024, integer=True, why="activations grow with the channels: 1024 is 8-64 times the default"),
        length=4)
    latent_dim: int = _const(256, "units", "ours",
        ("Size of the latent vector. code: 512. ours: 256 -- the released 512-unit ReLU latent had only 154 live "
        "units, so 256 is still well above what the authors' model used, and a smaller actor input."),
        valid=Range(1, 16_384, integer=True, why="the two 8192 x latent layers: 16 384 units are 1 GB of weights"))
    latent_activation: str = _const("none", "-", "ours",
        ("'none' | 'relu' | 'tanh' | 'layernorm', applied after the encoder's last Linear. code: 'relu'. ours: "
        "'none' -- a linear unit cannot die (ReLU units whose input is negative for every image get no gradient "
        "and stay at 0 for good: 358 of 512 in the released model; on our scenes: docs/performance-history.md, "
        "\"The autoencoder\"), and non-negativity buys nothing because the latent is standardised by "
        "``LatentScaler`` before the actor sees it."), choices=("none", "relu", "tanh", "layernorm"))
    lr: float = _const(1e-3, "1", "code",
        "Adam learning rate. code (predecessor regression AE): 1e-3.", valid=LEARNING_RATE_RANGE)
    batch_size: int = _const(32, "images", "code",
        ("Images per gradient step. code (predecessor): 32. A larger batch trains no more images a second on one "
        "CPU thread (measured in docs/performance-history.md, \"The autoencoder\"), so the authors' value is kept."),
        valid=Range(1, 4096, integer=True,
                    why="activations and their gradients, estimated from the layer shapes: 1-2 MB an image at "
                        "128 px, 4096 images 4-8 GB"))
    epochs: int = _const(6, "passes", "ours",
        ("Passes over the training images. code: >= 91 run, epoch 35 kept. ours: 6, a CPU budget (what the "
        "shipped model's 6 epochs took: docs/models.md); the best-validation epoch is kept, so look at "
        "history['val_loss'] to see whether more would help."), valid=EPOCHS_RANGE)
    images: int = _const(24_000, "images", "ours",
        ("At most this many dataset states train (and validate) the autoencoder, drawn by whole episodes; the "
        "shipped model used 24 000 (its training and held-out counts: docs/models.md)."),
        valid=Range(32, 10_000_000, integer=True,
                    why="low: two whole episodes (at most 16 states each), one to train on and one held out; "
                        "high: at most the dataset's states are used, so memory is the dataset's"))
    class_weighting: str = _const("inverse_sqrt_frequency", "-", "ours",
        ("'inverse_sqrt_frequency' | 'none' | 'w_table,w_target,w_obstacle' (e.g. '1,5,2'). Weights of the per-"
        "pixel cross-entropy. ours: inverse square root of each class's pixel frequency in the training set, "
        "normalised so the average pixel weight is 1. The target covers a small fraction of the pixels, so "
        "unweighted, predicting \"no target anywhere\" costs almost nothing; the square root reconstructs the "
        "target where no weighting does not, and the obstacles and the table better than full inverse frequency "
        "does (the held-out IoU measured: docs/performance-history.md, \"The autoencoder\")."),
        problem=class_weighting_problem)
    val_fraction: float = _const(0.1, "fraction", "ours",
        ("Fraction of the images held out for validation by ``split_train_val``. code (predecessor): 0.2 ordered "
        "split. ours: 0.1, random by group (episode) when groups are given."),
        valid=Range(0, 1, low_open=True, high_open=True))
    seed: int = _const(0, "-", "ours",
        "Seeds the weight initialisation (torch) and the per-epoch shuffles (numpy). ours.", valid=SEED_RANGE)


@dataclass(frozen=True)
class DDPGConfig(DictConfig):
    """Networks, losses and training schedule: what a user chooses. The widths the data set are ``NetworkSizes``;
    every checkpoint and agent file saves both (``singlib.ddpg_training.saved_config``)."""

    kind = "DDPG config"

    hidden: tuple = _const((512, 512, 512), "units", "paper",
        "Hidden layer widths of both actor and critic (ReLU). paper / code: 3 x 512.",
        valid=Range(1, 8192, integer=True, why="an 8192 x 8192 layer is 256 MB of weights, 1 GB with Adam's "
                                                "moments and the target network"))
    gamma: float = _const(0.9, "1", "paper",
        "Discount factor. paper / code.", valid=Range(0, 1))
    actor_lr: float = _const(1e-3, "1", "paper",
        "Adam learning rate of the actor. paper / code.", valid=LEARNING_RATE_RANGE)
    critic_lr: float = _const(1e-3, "1", "paper",
        "Adam learning rate of the critic. paper / code.", valid=LEARNING_RATE_RANGE)
    batch_size: int = _const(32, "transitions", "paper",
        ("Transitions per gradient step. paper: 32 (code ran 8). What a step and 50 epochs of 100 000 "
        "transitions cost on one CPU thread at batch 32 to 256 is measured in docs/performance-history.md, "
        "\"The batch-128 run\" (benchmarks/bench_learning.py)."),
        valid=Range(1, 65_536, integer=True,
                    why="estimated from the shapes: 65 536 x 512 floats are 134 MB a layer, ~3 GB over the "
                        "actor's and critic's layers, their gradients and the target networks"))
    epochs: int = _const(50, "passes", "paper",
        "Passes over the fixed dataset. paper: 50 (code ran 100).", valid=EPOCHS_RANGE)
    polyak: float = _const(0.999, "1", "paper",
        "Polyak coefficient of the target-network update. paper / code: 0.999; see polyak_convention.",
        valid=Range(0, 1))
    polyak_convention: str = _const("conventional", "-", "ours",
        ("'conventional': theta' <- polyak theta' + (1 - polyak) theta, a slowly trailing target (the paper's "
        "wording, ours). 'authors': theta' <- polyak theta + (1 - polyak) theta', the released code, a target "
        "that is almost the online network (no target network in effect)."), choices=("conventional", "authors"))
    preactivation_weight: float = _const(0.05, "1", "code",
        "Weight of the penalty on the actor's pre-tanh output, keeping it out of tanh's flat tails. code.",
        valid=Range(0, 1e6))
    preactivation_threshold: float = _const(1.0, "1", "code",
        "The penalty is weight * (m - threshold)^2 when m = mean |pre-tanh| > threshold, else 0. code: 1.",
        valid=Range(0, 1e6))
    seed: int = _const(0, "-", "ours",
        "Seeds the initial weights (torch) and the per-epoch shuffles (numpy). ours (code: torch seed 0 always).",
        valid=SEED_RANGE)
    shuffle: bool = _const(True, "-", "ours",
        ("A fresh random order of the transitions every epoch (ours). False: the stored order every epoch, whole "
        "episodes in sequence, as the released code's DataLoader(shuffle=False) -- an ablation."))
    critic_input: str = _const("full_state", "-", "paper",
        ("What the critic sees besides the action. 'full_state': the exact poses and sizes (paper / code, the "
        "asymmetric actor-critic). 'actor': the actor's own observation (latent + edges) -- an ablation that "
        "takes the privileged geometry away from the critic."), choices=("full_state", "actor"))
    method: str = _const("ddpg", "-", "ours",
        ("How the actor learns. 'ddpg': maximise the critic's Q (the paper), plus imitation_weight times the "
         "imitation loss when ``imitation`` names a heuristic (DDPG+BC, TD3+BC's form with ES or LES as the "
         "demonstrator). 'bc': behaviour cloning, the actor regressed onto the heuristic's action on every dataset "
         "state (the imitation loss alone; no critic is trained)."), choices=("ddpg", "bc"))
    imitation: str = _const("none", "-", "ours",
        ("The heuristic whose action a_h(o) on each dataset state the actor is pulled toward: 'none', 'es' or "
         "'les'. The imitation loss is d(pi(o), a_h)^2 = |u(a0) - u(a0_h)|^2 + (a1 - a1_h)^2 with u(x) = "
         "(cos pi x, sin pi x): the push angle pi a0 is compared on the circle, since a0 = +-1 are one direction "
         "(``singlib.ddpg.imitation_distance``)."), choices=("none", "es", "les"))
    imitation_weight: float = _const(0.0, "1", "ours",
        ("lambda of DDPG+BC: the actor loss is -Q + lambda d(pi(o), a_h)^2 + the pre-activation penalty. "
         "0 without imitation; the reproduction chooses it on the validation scenes from "
         "ReproductionConfig.imitation_weights. Ignored by method 'bc' (its loss is the imitation loss alone)."),
        valid=Range(0, 1e6))

    def check_rules(self):
        """Behaviour cloning needs a heuristic; DDPG+BC needs a heuristic and a weight, plain DDPG neither."""
        if self.method == "bc" and self.imitation == "none":
            raise ValueError("method 'bc' needs a heuristic to imitate: imitation must be 'es' or 'les'")
        if self.method == "ddpg" and (self.imitation == "none") != (self.imitation_weight == 0):
            raise ValueError(f"imitation {self.imitation!r} with imitation_weight {self.imitation_weight!r}: DDPG+BC "
                             "needs both a heuristic and a weight > 0, plain DDPG neither")


class NetworkSizes(NamedTuple):
    """The widths of the networks' inputs and outputs. The data set them, not the user: they are read from the
    training arrays (``singlib.ddpg_training.data_sizes``) and saved with the config in every agent file."""

    actor_dim: int
    """Actor input: the AE latent + 4 edge distances. code: 512 + 4 = 516. ours: 256 + 4 (our AE default)."""
    full_state_dim: int
    """Critic state: 14 objects x 10 + 4 edge distances (code)."""
    action_dim: int
    """(a0, a1) in [-1, 1]^2: push direction and distance (paper)."""

    def critic_state_dim(self, config: DDPGConfig) -> int:
        """Width of the critic's state input: full_state_dim, or actor_dim with ``config.critic_input='actor'``."""
        return self.actor_dim if config.critic_input == "actor" else self.full_state_dim


DEFAULT_SIZES = NetworkSizes(actor_dim=260, full_state_dim=144, action_dim=2)
"""The sizes of the default data: the default autoencoder's 256 latent units + 4 edge distances, the full state of
the paper's world (``singlib.observation.full_state``), the two action numbers (tests/test_ddpg.py checks them)."""


FLOAT_BYTES = 4
"""Bytes of one float32: every network and batch of training is float32."""
PARAMETER_COPIES = 6
"""Copies of each network parameter that training keeps: the weight, its gradient, Adam's two moments, the target
network's copy, and torch's temporaries (measured: ``benchmarks/bench_training_memory.py``)."""
ACTIVATION_COPIES = 4
"""Batch activations kept per layer and network in one gradient step: the online pass, its gradient, the target
network's pass and the actor's pass through the critic (measured: ``benchmarks/bench_training_memory.py``)."""


def training_memory_bytes(config: DDPGConfig, agents: int = 1, sizes: NetworkSizes = DEFAULT_SIZES) -> int:
    """Estimated memory (bytes) of training ``agents`` DDPG agents of ``config`` at once on data of ``sizes``: every
    parameter of the actor and the critic ``PARAMETER_COPIES`` times, plus one batch's activations of every layer
    ``ACTIVATION_COPIES`` times, float32. The dataset's arrays are counted where they are loaded."""
    actor = [sizes.actor_dim, *config.hidden, sizes.action_dim]
    critic = [sizes.critic_state_dim(config) + sizes.action_dim, *config.hidden, 1]
    parameters = sum(a * b + b for sizes in (actor, critic) for a, b in itertools.pairwise(sizes))
    activations = config.batch_size * sum(sum(sizes[1:]) for sizes in (actor, critic))
    return agents * FLOAT_BYTES * (PARAMETER_COPIES * parameters + ACTIVATION_COPIES * activations)


def check_training_memory(config: DDPGConfig, agents: int = 1, sizes: NetworkSizes = DEFAULT_SIZES) -> None:
    """ValueError (one line) if training ``agents`` agents of ``config`` at once cannot fit in the available memory:
    each field may be in its range while together they ask for gigabytes (8 layers of 8192 units, a batch of
    65 536)."""
    need, have = training_memory_bytes(config, agents, sizes), available_memory()
    if have is not None and need > have:
        raise ValueError(f"training {agents} agent(s) with --hidden {' '.join(map(str, config.hidden))} and "
                         f"--batch-size {config.batch_size} needs about {need / 1e9:.1f} GB of memory (weights, "
                         f"gradients, Adam's moments, target networks and a batch's activations), this machine has "
                         f"{have / 1e9:.1f} GB available: use smaller layers, a smaller batch or fewer agents")


PRESETS = {
    "paper": {},
    "cpu-budget": {"epochs": 20, "batch_size": 128},
}
"""Named DDPG schedules of the reproduction, as overrides of ``DDPGConfig``'s defaults. ``paper``: batch 32,
50 epochs (the paper's; the reported run, results/paper). ``cpu-budget``: batch 128, 20 epochs, the schedule of the
README's second table and the ablations (results/cpu-budget), which fitted this project's 2-core CPU before agents were
trained as one batched model."""


@dataclass(frozen=True)
class ReproductionConfig(DictConfig):
    """``singlib reproduce``: which agents, how many scenes, which schedule. The dataset, autoencoder and DDPG
    sizes are those stages' own configs (``DatasetConfig``, ``AutoencoderConfig``, ``DDPGConfig`` + ``preset``)."""

    kind = "reproduction config"

    seeds: tuple = _const((0, 1, 2), "seeds", "ours", "training seeds of every learned policy (paper: one agent "
                          "each); no seed twice", valid=SEED_RANGE, distinct=True)
    episodes: int = _const(200, "scenes", "paper", "evaluation scenes of every policy (the same scenes for all)",
                           valid=SCENES_LIMIT)
    quick_episodes: int = _const(50, "scenes", "ours", "evaluation scenes of --quick (the shipped models)",
                                 valid=SCENES_LIMIT)
    evaluation_seed: int = _const(1, "-", "code", "the seed the evaluation scenes are drawn from (the code's default)",
                                  valid=SEED_RANGE)
    validation_scenes: int = _const(200, "scenes", "ours",
                                    "validation scenes (disjoint from the evaluation ones) that pick each agent's "
                                    "best epoch; 50 saturated (8 of 9 agents hit 50/50 at some epoch); what 200 "
                                    "cost an agent-epoch is measured in docs/performance.md, \"Validation\"",
                                    valid=Range(0, 1_000_000, integer=True, bytes_each=8,
                                                why="scenes are played every epoch: 1 000 000 is days an epoch"))
    workers: int = _const(2, "processes", "ours", "processes for collection, training and evaluation",
                          valid=WORKERS_RANGE)
    preset: str = _const("paper", "-", "ours", "the DDPG schedule, a name in PRESETS", choices=tuple(PRESETS))
    imitation_weights: tuple = _const((0.1, 1.0, 10.0), "1", "ours",
                                      "--beyond: the lambdas of DDPG+BC tried on the first seed of each heuristic; "
                                      "the best on the validation scenes trains the other seeds (Q is O(1) here, "
                                      "the imitation loss 0-8)", valid=Range(0, 1e6, low_open=True))

    def ddpg_overrides(self) -> dict:
        """The preset's changes to DDPGConfig's defaults."""
        return dict(PRESETS[self.preset])


REPRODUCTION = ReproductionConfig()
"""The reproduction's defaults (seeds, evaluation and validation scenes, workers), the one instance every module
reads its defaults from."""

DEVICE_CHOICES = ("auto", "cpu", "cuda")
"""The values of every ``--device`` option (``singlib.device.resolve_device``)."""
BACKENDS = ("local", "ray")
"""Where ``singlib.training.train_many`` runs its slices: local processes (the default), or Ray tasks on a cluster."""
ENSEMBLE_THREADS = 1
"""Torch threads of each process that ``train_many`` starts (one: a process a core)."""


STAGE_CONFIGS = (SingulationConfig, HeuristicsConfig, DatasetConfig, AutoencoderConfig, DDPGConfig,
                 ReproductionConfig)
"""Every stage's config, in pipeline order (``singlib config`` prints them all)."""
