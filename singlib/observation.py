"""What the robot sees: heightmap H, target mask M, visual state V, full state.

THE IMAGE-AXIS CONVENTION (the one place it is defined; tested in
``tests/test_observation.py``). Images are ``image_size x image_size`` arrays
over the whole table, indexed ``[row, col]``:

* column grows with +x (left to right),
* row grows with -y (top to bottom: the camera looks down with +y up),
* pixel ``(row, col)`` covers a square of side ``pixel_size`` whose centre is
  ``x = -W/2 + (col + 0.5) * pixel_size``, ``y = +W/2 - (row + 0.5) * pixel_size``
  (W = workspace side).

So a direction (dx, dy) in the world is (dcol, drow) = (dx, -dy) in the image.
A pixel belongs to a box when its centre lies inside the box's footprint.

Everything else uses these functions: ``world_to_pixel`` and ``pixel_to_world`` (points), ``pixel_column``,
``pixel_row``, ``pixel_centre_x`` and ``pixel_centre_y`` (one axis), ``image_step_to_world`` (directions).
"""

from __future__ import annotations

import math

import numpy as np

from .config import SingulationConfig
from .geometry import Box, footprint_distances

TABLE, TARGET, OBSTACLE = 0.0, 0.5, 1.0
"""The three values of the visual state V."""


_CODE_VALUES = np.array([TABLE, TARGET, OBSTACLE], np.float32)
"""V's value of each class code: 0 table, 1 target, 2 obstacle."""


def codes_from_visual_state(visual_state) -> np.ndarray:
    """V (any leading shape, values 0 / 0.5 / 1) -> uint8 class codes of the same shape (0 / 1 / 2).

    Raises ValueError if any value is not one of 0, 0.5, 1 (to within 1e-6), or is NaN.
    """
    v = np.asarray(visual_state, dtype=np.float64)
    doubled = v * 2.0
    codes = np.rint(doubled)
    bad = ~((np.abs(doubled - codes) <= 2e-6) & (codes >= 0) & (codes <= 2))
    if bad.any():
        examples = np.unique(v[bad])[:5].tolist()
        raise ValueError(f"visual state values must be 0 (table), 0.5 (target) or 1 (obstacle); "
                         f"found {int(bad.sum())} other values, e.g. {examples}")
    return codes.astype(np.uint8)


def visual_state_from_codes(codes) -> np.ndarray:
    """uint8 (or any integer) class codes 0 / 1 / 2, any shape -> float32 V of the same shape (0 / 0.5 / 1).

    Raises ValueError for non-integer dtypes or values outside {0, 1, 2}.
    """
    codes = np.asarray(codes)
    check_codes(codes, "codes")
    return _CODE_VALUES[codes]


def check_codes(codes: np.ndarray, name: str, image_size: int | None = None) -> None:
    """Raise ValueError unless ``codes`` is an integer array with values in {0, 1, 2} (and (N, s, s) if asked)."""
    if not np.issubdtype(codes.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array of class codes 0/1/2, got dtype {codes.dtype} "
                         f"(use codes_from_visual_state to convert a float V)")
    if image_size is not None and (codes.ndim != 3 or codes.shape[1:] != (image_size, image_size)):
        raise ValueError(f"{name} must have shape (N, {image_size}, {image_size}), got {codes.shape}")
    if codes.size and (codes.min() < 0 or codes.max() > 2):
        raise ValueError(f"{name} values must be 0 (table), 1 (target) or 2 (obstacle); "
                         f"found values in [{codes.min()}, {codes.max()}]")


def world_to_pixel(xy, config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """World points (m), shape (..., 2) as (x, y) -> continuous pixel coords (..., 2) as (row, col).

    Integer results are pixel centres; ``np.floor(result + 0.5)`` is the pixel index.
    """
    xy = np.asarray(xy, dtype=float)
    return np.stack([pixel_row(xy[..., 1], config), pixel_column(xy[..., 0], config)], -1)


def pixel_column(x, config: SingulationConfig = SingulationConfig()):
    """The continuous pixel column of world x (m): integers are pixel centres."""
    return (x + config.half_workspace) / config.pixel_size - 0.5


def pixel_row(y, config: SingulationConfig = SingulationConfig()):
    """The continuous pixel row of world y (m): rows grow with -y."""
    return (config.half_workspace - y) / config.pixel_size - 0.5


def pixel_centre_x(col, config: SingulationConfig = SingulationConfig()):
    """World x (m) of the centre of pixel column(s) ``col`` (continuous pixel coordinates)."""
    return -config.half_workspace + (col + 0.5) * config.pixel_size


def pixel_centre_y(row, config: SingulationConfig = SingulationConfig()):
    """World y (m) of the centre of pixel row(s) ``row``: rows grow with -y."""
    return config.half_workspace - (row + 0.5) * config.pixel_size


def image_step_to_world(drow, dcol) -> tuple:
    """The world direction (dx, dy) of an image step (drow, dcol): (dcol, -drow)."""
    return dcol, -drow


def pixel_to_world(rc, config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """Pixel coords (..., 2) as (row, col) -> world points (..., 2) as (x, y) in metres."""
    rc = np.asarray(rc, dtype=float)
    return np.stack([pixel_centre_x(rc[..., 1], config), pixel_centre_y(rc[..., 0], config)], -1)


def pixel_centres(config: SingulationConfig = SingulationConfig()) -> tuple[np.ndarray, np.ndarray]:
    """World x and y (m) of every pixel centre, two (image_size, image_size) arrays."""
    n = config.image_size
    rows, cols = np.mgrid[0:n, 0:n]
    xy = pixel_to_world(np.stack([rows, cols], -1), config)
    return xy[..., 0], xy[..., 1]


def _footprint_windows(boxes: list[Box], config: SingulationConfig) -> list:
    """The pixels each footprint covers: for every box, None if it is wholly off the image, else a
    (row slice, col slice) window of the image and a bool mask over it (True where the pixel centre lies inside).

    All boxes are tested in one set of array operations: each box's window starts at the first row and column
    whose centres can be within reach (the half-diagonal) of its centre and is ``size`` pixels a side, the
    widest window any box needs; the pixels past a box's own reach are more than a pixel from it and so never
    inside. Every pixel is tested by the same arithmetic, one element at a time, as a window of its own would
    test it: the masks do not depend on the other boxes.
    """
    n = config.image_size
    starts, ends = [], []                                  # (first row, first col), (row, col) past the reach
    for box in boxes:
        reach = math.hypot(box.half_length, box.half_width)
        # The pixels whose centres can be within reach of the box centre (floor and ceil: never one too few).
        starts.append((math.floor(pixel_row(box.y + reach, config)),
                       math.floor(pixel_column(box.x - reach, config))))
        ends.append((math.ceil(pixel_row(box.y - reach, config)) + 1,
                     math.ceil(pixel_column(box.x + reach, config)) + 1))
    first = np.array(starts).reshape(-1, 2)
    size = int((np.array(ends).reshape(-1, 2) - first).max(initial=1))
    steps = np.arange(size)
    poses = np.array([(box.x, box.y, box.yaw, box.half_length, box.half_width) for box in boxes]).reshape(-1, 5)
    x, y, half_length, half_width = (poses[:, k, None, None] for k in (0, 1, 3, 4))
    px = pixel_centre_x(first[:, 1, None, None] + steps[None, None, :], config) - x     # (k, 1, size)
    py = pixel_centre_y(first[:, 0, None, None] + steps[None, :, None], config) - y     # (k, size, 1)
    c = np.array([math.cos(box.yaw) for box in boxes]).reshape(-1, 1, 1)
    si = np.array([math.sin(box.yaw) for box in boxes]).reshape(-1, 1, 1)
    inside = (np.abs(c * px + si * py) <= half_length) & (np.abs(c * py - si * px) <= half_width)
    windows = []
    for (r0, c0), (r1, c1), mask in zip(starts, ends, inside, strict=True):
        top, left = max(r0, 0), max(c0, 0)                 # the window cut at the image border
        bottom, right = min(r1, n), min(c1, n)
        if top >= bottom or left >= right:
            windows.append(None)
            continue
        windows.append(((slice(top, bottom), slice(left, right)), mask[top - r0:bottom - r0, left - c0:right - c0]))
    return windows


def heightmap_and_mask(boxes: list[Box], config: SingulationConfig = SingulationConfig()):
    """Render the table from above.

    boxes: the objects on the table, boxes[0] the target.
    Returns H (image_size, image_size) float32, the height (m) of the tallest
    object over each pixel, 0 on the table; and M (same shape) bool, the pixels
    where the target is the topmost object.
    """
    n = config.image_size
    heights = np.zeros((n, n), np.float32)
    owner = np.full((n, n), -1, np.int16)
    for index, (box, window) in enumerate(zip(boxes, _footprint_windows(boxes, config), strict=True)):
        if window is None:
            continue
        region, inside = window
        covered = inside & (heights[region] < box.height)
        heights[region][covered] = box.height
        owner[region][covered] = index
    return heights, owner == 0


def visual_state(heightmap: np.ndarray, target_mask: np.ndarray) -> np.ndarray:
    """V from H and M: 0 table, 0.5 target, 1 obstacle of any height. float32, same shape."""
    v = np.where(heightmap > 0, np.float32(OBSTACLE), np.float32(TABLE))
    v[target_mask] = TARGET
    return v


def edge_distances(target: Box, config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """Distances of the target centre to the right, left, top and bottom table edges.

    (W/2 - x, W/2 + x, W/2 - y, W/2 + y) / edge_scale, float32 shape (4,)
    (the code's order and scale; centre, not footprint, distances).
    """
    half = config.half_workspace
    d = np.array([half - target.x, half + target.x, half - target.y, half + target.y])
    return (d / config.edge_scale).astype(np.float32)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation by yaw about +z."""
    return (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))


def full_state(boxes: list[Box], config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """The critic's input, float32 shape (max_objects * 10 + 4,) = (144,).

    Rows of 10: (x, y, z) relative to the target centre, yaw quaternion
    (w, x, y, z), half-extents (l, w, h). Row 0 is the target; then the
    obstacles whose footprint is within full_state_radius of the target's,
    nearest centre first; zero padded. Then the 4 edge distances.
    """
    target, obstacles = boxes[0], list(boxes[1:])
    rows = np.zeros((config.max_objects, 10), np.float32)
    if obstacles:
        near = footprint_distances(target, obstacles) <= config.full_state_radius
        obstacles = [o for o, keep in zip(obstacles, near, strict=False) if keep]
    offsets = [np.array([b.x - target.x, b.y - target.y, b.half_height - target.half_height]) for b in obstacles]
    order = np.argsort([np.hypot(o[0], o[1]) for o in offsets], kind="stable")
    chosen = [target, *[obstacles[i] for i in order][:config.max_objects - 1]]
    for i, box in enumerate(chosen):
        rel = (box.x - target.x, box.y - target.y, box.half_height - target.half_height)
        rows[i] = (*rel, *yaw_quaternion(box.yaw), box.half_length, box.half_width, box.half_height)
    return np.concatenate([rows.ravel(), edge_distances(target, config)])


def observe(boxes: list[Box], config: SingulationConfig = SingulationConfig()) -> dict:
    """Every observation of a scene at once: heightmap, target_mask, visual_state, full_state, edge_distances."""
    heights, mask = heightmap_and_mask(boxes, config)
    return {
        "heightmap": heights,
        "target_mask": mask,
        "visual_state": visual_state(heights, mask),
        "full_state": full_state(boxes, config),
        "edge_distances": edge_distances(boxes[0], config),
    }


def visual_image(visual_state: np.ndarray) -> np.ndarray:
    """V as an image that image libraries recognise: uint8, channel first, (1, s, s), V x 255 rounded.

    Table 0, target 128, obstacle 255; divided by 255 (as Stable-Baselines3 does) it is V to within 0.002.
    """
    return np.rint(np.asarray(visual_state, np.float32) * 255).astype(np.uint8)[None]


def observation_bounds(config: SingulationConfig = SingulationConfig()) -> dict:
    """The real bounds of edge_distances (4,) and full_state (max_objects * 10 + 4,): {name: (low, high)}, float32.

    Obstacles are on the table (one whose centre leaves it is removed); the target's centre is on it until the
    push that ends the episode 'fell', which leaves it past the edge by less than a table side (a push moves it
    at most d_max plus a few box sizes; a soak of 10 000 random episodes saw 0.13 m). So the target's centre is in
    [-W/2 - W, W/2 + W]^2 with W the table side, and every bound below follows from that, the box sizes an
    explicit scene may have (half-extents up to W/2) and the layout of ``full_state``.
    """
    side, half = config.workspace_size, config.half_workspace
    reach = half + side                                            # farthest a target centre can be, per axis
    edge_low, edge_high = (half - reach) / config.edge_scale, (half + reach) / config.edge_scale
    rel = side / 2 + reach                                         # |obstacle centre - target centre| per axis
    # a row: relative x, y, z; the yaw quaternion's w, x, y, z (components of a unit quaternion); l, w, h
    row_low = [-rel, -rel, -half, -1.0, -1.0, -1.0, -1.0, 0.0, 0.0, 0.0]
    row_high = [rel, rel, half, 1.0, 1.0, 1.0, 1.0, half, half, half]
    low = np.concatenate([np.tile(row_low, config.max_objects), np.full(4, edge_low)]).astype(np.float32)
    high = np.concatenate([np.tile(row_high, config.max_objects), np.full(4, edge_high)]).astype(np.float32)
    return {"edge_distances": (np.full(4, edge_low, np.float32), np.full(4, edge_high, np.float32)),
            "full_state": (low, high)}
