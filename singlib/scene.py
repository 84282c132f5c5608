"""Scenes: the random clutter of environment.md's "Starting state", and scenes written by hand.

A random scene is drawn in this order (the authors' generator, in 2D):

1. hug or not (probability 0.5);
2. the target: half-height, half-length, half-width, then a position at a
   half-normal fraction of the free distance along a random direction, then a yaw;
3. 8-13 obstacles (exactly 13 with probability 0.2), each at an exponential
   gap from the target (mean 1 cm) along a random direction, with a random yaw;
4. placement without overlap: in PyBullet overlapping boxes were dropped and
   pushed apart by the solver; a 2D solver explodes on large overlaps, so here
   an obstacle that would land on the target (enter its footprint shrunk by
   3 mm) is dropped, as the authors' clean-up drops it, and one that overlaps
   another box slides outward along its ray until it is free;
5. hug: every obstacle pulled toward the target with 20 N for 1.25 s; settle;
6. clean-up of obstacles over the target or off the table, and rejection of a
   scene whose target is already singulated or was shoved off the table
   (drawn again from the same stream).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from .config import SingulationConfig
from .geometry import (Box, first_free_along_ray, footprint_distances, overlaps_any, penetration_depths,
                       rectangles_of)
from .sim import Simulator

OVERLAP_TOLERANCE = 1e-4
"""Explicit scenes may not overlap by more than this (m)."""


def shrunk(box: Box, inset: float) -> Box:
    """The same footprint with every side moved inward by ``inset`` (m)."""
    return Box(box.x, box.y, box.yaw, max(box.half_length - inset, 1e-6), max(box.half_width - inset, 1e-6),
               box.half_height)


def _draw_size(rng: np.random.Generator, config: SingulationConfig) -> tuple[float, float, float]:
    half_height = rng.uniform(*config.half_height_range)
    half_length = rng.uniform(*config.half_length_range)
    half_width = rng.uniform(config.half_width_min, half_length)
    return half_length, half_width, half_height


def draw_target(rng: np.random.Generator, config: SingulationConfig = SingulationConfig()) -> Box:
    """The target box: size, then position (a half-normal share of the free distance along a direction), yaw."""
    half_length, half_width, half_height = _draw_size(rng, config)
    half_length, half_width = half_length * config.target_scale, half_width * config.target_scale  # a shift
    phi = rng.uniform(0, 2 * math.pi)
    to_border = config.half_workspace / max(abs(math.cos(phi)), abs(math.sin(phi)))
    free = to_border - math.hypot(half_length, half_width)
    radius = min(1.0, abs(rng.normal(0.0, config.target_radius_sigma))) * free
    if config.target_margin_scale != 1:          # a shift: the margin left to the border scaled (singlib.shifts)
        radius = free - config.target_margin_scale * (free - radius)
    yaw = rng.uniform(0, 2 * math.pi)
    return Box(radius * math.cos(phi), radius * math.sin(phi), yaw, half_length, half_width, half_height)


def place_obstacle(placed: list[Box], size: tuple[float, float, float], gap: float, angle: float, yaw: float,
                   config: SingulationConfig = SingulationConfig()) -> Box | None:
    """Place one obstacle along a ray from the target (placed[0]) without overlapping ``placed``.

    It starts at distance gap + target half-length + its own half-length from
    the target's centre. If it would enter the target's footprint shrunk by
    target_inset it is dropped (None): in 3D it would have landed on the target.
    Otherwise it slides outward in placement_step steps to the first spot that
    keeps placement_clearance from every placed box; None if that spot is off the table.
    """
    target = placed[0]
    half_length, half_width, _half_height = size
    start = gap + target.half_length + max(half_length, half_width)
    direction = np.array([math.cos(angle), math.sin(angle)])
    first = Box(target.x + start * direction[0], target.y + start * direction[1], yaw, *size)
    if overlaps_any((first.x, first.y), yaw, half_length, half_width,
                    rectangles_of([shrunk(target, config.target_inset)])):
        return None
    # Only spots whose centre is on the table: an obstacle beyond the edge would fall.
    if max(abs(first.x), abs(first.y)) > config.half_workspace:
        return None
    to_edge = min((math.copysign(config.half_workspace, d) - p) / d if d else math.inf
                  for p, d in ((first.x, direction[0]), (first.y, direction[1])))
    radii = start + config.placement_step * np.arange(int(max(to_edge, 0) / config.placement_step) + 1)
    index = first_free_along_ray(np.array([target.x, target.y]), direction, radii, yaw, half_length, half_width,
                                 rectangles_of(placed), config.placement_clearance)
    if index is None:
        return None
    x, y = np.array([target.x, target.y]) + radii[index] * direction
    return Box(float(x), float(y), yaw, *size)


def draw_scene(rng: np.random.Generator, config: SingulationConfig = SingulationConfig()) -> tuple[list[Box], bool]:
    """Draw one random scene's boxes (target first) and whether to hug. No physics yet."""
    hug = bool(rng.random() < config.hug_probability)
    target = draw_target(rng, config)
    low, high = config.n_obstacles_range
    max_count = bool(rng.random() < config.prob_max_obstacles)
    count = int(high) if max_count else int(rng.integers(low, high + 1))
    gap_mean = config.obstacle_gap_mean_spread if (max_count and hug) else config.obstacle_gap_mean
    boxes = [target]
    for _ in range(count):
        half_length, half_width, half_height = _draw_size(rng, config)
        size = (half_length, half_width, half_height * config.obstacle_height_scale)   # a shift when not 1
        gap = rng.exponential(gap_mean)
        angle = rng.uniform(0, 2 * math.pi)
        yaw = rng.uniform(0, 2 * math.pi)
        obstacle = place_obstacle(boxes, size, gap, angle, yaw, config)
        if obstacle is not None:
            boxes.append(obstacle)
    return boxes, hug


def is_singulated(boxes: list[Box], distance: float) -> bool:
    """True when the target (boxes[0]) is farther than ``distance`` (m) from every other footprint."""
    return bool(np.all(footprint_distances(boxes[0], boxes[1:]) > distance))


def clean_up(sim: Simulator, config: SingulationConfig = SingulationConfig()) -> list[int]:
    """Remove obstacles off the table or over the target (its footprint shrunk by target_inset)."""
    removed = sim.remove_fallen()
    indices = sim.obstacle_indices()
    if indices:
        inner = rectangles_of([shrunk(sim.objects[0].box(), config.target_inset)])
        depth = penetration_depths(rectangles_of([sim.objects[i].box() for i in indices]), inner)[:, 0]
        for i, d in zip(indices, depth, strict=False):
            if d > 0:
                sim.remove(i)
                removed.append(i)
    return removed


def build_simulator(boxes: list[Box], config: SingulationConfig = SingulationConfig()) -> Simulator:
    """A simulator holding these boxes (boxes[0] the target), with the finger at the target's mid-height."""
    sim = Simulator(config)
    sim.set_push_height(boxes[0].half_height)  # h = target height / 2 = its half-height
    for box in boxes:
        sim.add_box(box)
    return sim


def random_scene(rng: np.random.Generator, config: SingulationConfig = SingulationConfig()) -> tuple[Simulator, dict]:
    """A settled random scene whose target is not yet singulated.

    Returns the simulator and facts about the draw: attempts, hugged, settled, removed, singulated (False).
    Raises RuntimeError if max_scene_attempts draws were all singulated.
    """
    sim, facts, _ = record_random_scene(rng, config)
    return sim, facts


@dataclass(frozen=True)
class SceneRecipe:
    """How a random scene was built, to build it again without drawing it (``replay_scene``).

    boxes: the accepted draw (target first), before any physics. log: what was then done to the simulator
    (``Simulator.stop_log``). max_speed_seen: the simulator's peak speed after it (recorded by the tests the replay
    skips). facts: ``random_scene``'s facts about the draw.
    """

    boxes: tuple[Box, ...]
    log: tuple
    max_speed_seen: float
    facts: dict


def record_random_scene(rng: np.random.Generator, config: SingulationConfig = SingulationConfig()
                        ) -> tuple[Simulator, dict, SceneRecipe]:
    """``random_scene``, and the recipe that builds the same settled scene again (``replay_scene``)."""
    for attempt in range(1, config.max_scene_attempts + 1):
        boxes, hug = draw_scene(rng, config)
        sim = build_simulator(boxes, config)
        sim.start_log()
        if hug:
            sim.hug(config.hug_force, config.hug_duration)
        settled = sim.settle()
        removed = clean_up(sim, config)
        log = sim.stop_log()
        # A hug can shove the target off the table: such a scene is drawn again, like a singulated one.
        if not sim.target_fell() and not is_singulated(sim.boxes(), config.singulation_distance):
            facts = {"attempts": attempt, "hugged": hug, "settled": settled, "removed": len(removed),
                     "singulated": False}
            return sim, facts, SceneRecipe(tuple(boxes), log, sim.max_speed_seen, dict(facts))
    raise RuntimeError(f"no unsingulated scene in {config.max_scene_attempts} draws; check the scene config")


def replay_scene(recipe: SceneRecipe, config: SingulationConfig = SingulationConfig()) -> tuple[Simulator, dict]:
    """The settled scene of ``recipe`` built again: its boxes in a new simulator, then its log replayed
    (``Simulator.replay``). The same bodies bit for bit as ``record_random_scene`` left, without the draw, the
    rejected draws and the tests that decided the physics (tests/test_scene.py). ``config`` must be the one the
    recipe was recorded with. Returns (simulator, facts) like ``random_scene``."""
    sim = build_simulator(list(recipe.boxes), config)
    sim.replay(recipe.log)
    sim.max_speed_seen = recipe.max_speed_seen
    return sim, dict(recipe.facts)


SCENE_FIELDS = ("x", "y", "yaw", "half_extents")
MIN_HALF_EXTENT = 0.001
"""The smallest half-size of a given box, m (2 mm across): far below the paper's boxes (centimetres), and a box of
1e-300 m would reach the physics and fail there (pymunk asserts on a degenerate shape)."""


def _is_finite_number(value) -> bool:
    """A real, finite number; booleans are not numbers here (True would silently be 1 m)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)


def _check_target(target: Box, config: SingulationConfig):
    """An explicit target must be visible in V in any pose and lie wholly on the table, as a drawn one does.

    Visible: a rectangle at least sqrt(2) pixels across covers a pixel centre however it is turned (its
    inscribed axis-aligned square is a pixel wide); a narrower one can vanish from V, and ES and LES need it.
    """
    least = config.pixel_size / math.sqrt(2)
    if target.half_width < least or target.half_length < least:
        raise ValueError(f"target: half-extents ({target.half_length}, {target.half_width}) m are smaller than "
                         f"{least * 1000:.2f} mm: the target could cover no pixel of the {config.image_size} px "
                         f"image (ES, LES and the agents need to see it)")
    reach = np.abs(target.corners()).max()
    if reach > config.half_workspace:
        raise ValueError(f"target: its footprint reaches {reach:.4f} m from the table's centre, off the table "
                         f"[-{config.half_workspace}, {config.half_workspace}]^2; a target must lie wholly on it")


def boxes_from_dicts(objects, config: SingulationConfig = SingulationConfig()) -> list[Box]:
    """Validate an explicit scene and turn it into boxes.

    objects: a list of dicts ``{"x", "y", "yaw", "half_extents": (l, w, h)}`` in
    metres and radians, the first one the target. Raises ValueError naming the
    object and field for missing fields, values that are not finite numbers
    (booleans included), non-positive sizes, centres off the table, a target
    narrower than sqrt(2) pixels or not wholly on the table, or footprints
    overlapping by more than 0.1 mm.
    """
    if isinstance(objects, dict) or not hasattr(objects, "__len__") or len(objects) == 0:
        raise ValueError("options['objects'] must be a non-empty list of object dicts, the first one the target")
    if len(objects) > config.max_objects:
        raise ValueError(f"options['objects'] has {len(objects)} objects; at most max_objects = {config.max_objects}")
    boxes = []
    for i, obj in enumerate(objects):
        name = "target" if i == 0 else f"object {i}"
        if not isinstance(obj, dict):
            raise ValueError(f"{name} must be a dict with fields {SCENE_FIELDS}, got {type(obj).__name__}")
        missing = [f for f in SCENE_FIELDS if f not in obj]
        if missing:
            raise ValueError(f"{name} is missing field(s) {missing}")
        unknown = sorted(set(obj) - set(SCENE_FIELDS))
        if unknown:
            raise ValueError(f"{name} has unknown field(s) {unknown}; allowed: {SCENE_FIELDS}")
        for f in ("x", "y", "yaw"):
            if not _is_finite_number(obj[f]):
                raise ValueError(f"{name}: field {f!r} must be a finite number, got {obj[f]!r}")
        half = obj["half_extents"]
        if (not isinstance(half, (list, tuple, np.ndarray)) or len(half) != 3
                or not all(_is_finite_number(h) for h in half)):
            raise ValueError(f"{name}: field 'half_extents' must be a list or tuple of three finite numbers (l, w, h) "
                             f"in m, got {half!r}")
        if min(half) < MIN_HALF_EXTENT:
            raise ValueError(f"{name}: field 'half_extents' must be at least {MIN_HALF_EXTENT} m each (half-sizes "
                             f"in m; a smaller box cannot be simulated), got {tuple(half)}")
        if max(half) > config.half_workspace:
            raise ValueError(f"{name}: field 'half_extents' {tuple(half)} is larger than the table")
        if abs(obj["x"]) > config.half_workspace or abs(obj["y"]) > config.half_workspace:
            raise ValueError(f"{name}: its centre ({obj['x']}, {obj['y']}) is off the table "
                             f"[-{config.half_workspace}, {config.half_workspace}]^2")
        boxes.append(Box(float(obj["x"]), float(obj["y"]), float(obj["yaw"]), *map(float, half)))
    _check_target(boxes[0], config)
    if len(boxes) > 1:
        depth = penetration_depths(rectangles_of(boxes), rectangles_of(boxes))
        np.fill_diagonal(depth, -np.inf)
        i, j = np.unravel_index(np.argmax(depth), depth.shape)
        if depth[i, j] > OVERLAP_TOLERANCE:
            raise ValueError(f"objects {i} and {j} overlap by {depth[i, j] * 1000:.1f} mm; "
                             f"footprints may not overlap (index 0 is the target)")
    return boxes


def explicit_scene(objects, config: SingulationConfig = SingulationConfig()) -> tuple[Simulator, dict]:
    """A simulator holding a scene written by hand (validated; no rejection, no hug).

    A scene whose target is already singulated (a lone target, say, to study a
    push) is kept, not rejected: the facts say ``singulated: True``, and its
    first push ends the episode (singulated, unless the target falls).
    """
    sim = build_simulator(boxes_from_dicts(objects, config), config)
    settled = sim.settle()
    singulated = is_singulated(sim.boxes(), config.singulation_distance)
    return sim, {"attempts": 1, "hugged": False, "settled": settled, "removed": 0, "singulated": singulated}
