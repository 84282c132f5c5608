"""Top-down pictures of a scene (RGB uint8 arrays), for ``env.render()`` and figures.

Obstacles are shaded by height (light = short, dark = tall), the target is red,
the last push is drawn as the finger square at p1 and an arrow to p2.
"""

from __future__ import annotations

import cv2
import numpy as np

from .config import SingulationConfig
from .geometry import Box, box_corners

TABLE_RGB = (236, 232, 222)
TARGET_RGB = (214, 39, 40)
FINGER_RGB = (31, 119, 180)


def _to_pixels(points: np.ndarray, config: SingulationConfig, size: int) -> np.ndarray:
    """World (x, y) in m -> image (col, row) in pixels of a size x size picture (row grows with -y)."""
    half = config.half_workspace
    scale = size / config.workspace_size
    return np.stack([(points[..., 0] + half) * scale, (half - points[..., 1]) * scale], -1)


def height_colour(height: float, config: SingulationConfig) -> tuple[int, int, int]:
    """Grey-blue shade of an obstacle of this full height (m): darker is taller."""
    low, high = (2 * h for h in config.half_height_range)
    t = float(np.clip((height - low) / max(high - low, 1e-9), 0, 1))
    return tuple(round(v) for v in (np.array([170, 180, 200]) * (1 - t) + np.array([40, 50, 75]) * t))


def render_scene(boxes: list[Box], config: SingulationConfig = SingulationConfig(), plan=None,
                 size: int = 384) -> np.ndarray:
    """An RGB image (size, size, 3) uint8 of the table seen from above; boxes[0] is the target.

    plan: an optional ``PushPlan`` drawn as the finger at p1 and an arrow p1 -> p2.
    """
    shift = 4  # sub-pixel precision of OpenCV drawing: coordinates in 1/16 pixel
    image = np.empty((size, size, 3), np.uint8)
    image[:] = TABLE_RGB

    def polygon(corners, colour, outline=None):
        pts = np.round(_to_pixels(corners, config, size) * (1 << shift)).astype(np.int32)
        cv2.fillConvexPoly(image, pts, colour, lineType=cv2.LINE_AA, shift=shift)
        if outline is not None:
            cv2.polylines(image, [pts], True, outline, 1, cv2.LINE_AA, shift)

    order = sorted(range(1, len(boxes)), key=lambda i: boxes[i].height)
    for i in order:  # short first, so a taller neighbour is drawn on top
        b = boxes[i]
        polygon(b.corners(), height_colour(b.height, config), (20, 20, 20))
    if boxes:
        polygon(boxes[0].corners(), TARGET_RGB, (90, 0, 0))
    if plan is not None:
        finger = box_corners(np.array([[*plan.p1, plan.theta]]), np.full((1, 2), config.finger_size / 2))[0]
        polygon(finger, FINGER_RGB)
        a, b = _to_pixels(np.array([plan.p1, plan.p2]), config, size)
        cv2.arrowedLine(image, tuple(int(v) for v in np.round(a)), tuple(int(v) for v in np.round(b)),
                        FINGER_RGB, max(1, size // 192), cv2.LINE_AA, tipLength=0.2)
    return image
