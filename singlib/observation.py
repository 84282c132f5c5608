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
"""

from __future__ import annotations

import math

import numpy as np

from .config import SingulationConfig
from .geometry import Box, footprint_distances

TABLE, TARGET, OBSTACLE = 0.0, 0.5, 1.0
"""The three values of the visual state V."""


def world_to_pixel(xy, config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """World points (m), shape (..., 2) as (x, y) -> continuous pixel coords (..., 2) as (row, col).

    Integer results are pixel centres; ``np.floor(result + 0.5)`` is the pixel index.
    """
    xy = np.asarray(xy, dtype=float)
    s, half = config.pixel_size, config.half_workspace
    col = (xy[..., 0] + half) / s - 0.5
    row = (half - xy[..., 1]) / s - 0.5
    return np.stack([row, col], -1)


def pixel_to_world(rc, config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """Pixel coords (..., 2) as (row, col) -> world points (..., 2) as (x, y) in metres."""
    rc = np.asarray(rc, dtype=float)
    s, half = config.pixel_size, config.half_workspace
    x = -half + (rc[..., 1] + 0.5) * s
    y = half - (rc[..., 0] + 0.5) * s
    return np.stack([x, y], -1)


def pixel_centres(config: SingulationConfig = SingulationConfig()) -> tuple[np.ndarray, np.ndarray]:
    """World x and y (m) of every pixel centre, two (image_size, image_size) arrays."""
    n = config.image_size
    rows, cols = np.mgrid[0:n, 0:n]
    xy = pixel_to_world(np.stack([rows, cols], -1), config)
    return xy[..., 0], xy[..., 1]


def _footprint_window(box: Box, config: SingulationConfig):
    """The pixels a footprint covers: a (row slice, col slice) window and a bool mask over it.

    A pixel is covered when its centre lies inside the footprint. Returns None
    if the footprint is entirely off the image.
    """
    n, s, half = config.image_size, config.pixel_size, config.half_workspace
    reach = math.hypot(box.half_length, box.half_width)
    c0 = max(int((box.x - reach + half) / s), 0)
    c1 = min(int((box.x + reach + half) / s) + 1, n)
    r0 = max(int((half - box.y - reach) / s), 0)
    r1 = min(int((half - box.y + reach) / s) + 1, n)
    if c0 >= c1 or r0 >= r1:
        return None
    px = (-half - box.x + s / 2) + s * np.arange(c0, c1)[None, :]   # pixel-centre x - box x, (1, w)
    py = (half - box.y - s / 2) - s * np.arange(r0, r1)[:, None]    # pixel-centre y - box y, (h, 1)
    c, si = math.cos(box.yaw), math.sin(box.yaw)
    inside = (np.abs(c * px + si * py) <= box.half_length) & (np.abs(c * py - si * px) <= box.half_width)
    return (slice(r0, r1), slice(c0, c1)), inside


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
    for index, box in enumerate(boxes):
        window = _footprint_window(box, config)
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
