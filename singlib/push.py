"""The push-target primitive: where the finger comes down (p1), where it stops (p2).

Given theta and d (see ``singlib.actions``), with u = (cos theta, sin theta):

* the push height h is half the target's height: the finger hits the target
  and obstacles taller than h, and passes over shorter ones;
* **p1**: walk from the target centre c backward along -u in steps of
  p1_search_step until a square patch aligned with u, of side patch_size*sqrt(2)
  (the diagonal of the 1.7 cm check square), overlaps nothing taller than h,
  the target included. The finger comes down there, so it lands on nothing;
* **p2** = c + d u (the released code, default) or p1 + d u (the paper).

The search is done on the exact footprints rather than on heightmap pixels
(the code's 1.3 mm pixels), so it never misses a thin corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import SingulationConfig
from .geometry import Box, first_free_along_ray, overlaps_any, rectangles_of


@dataclass(frozen=True)
class PushPlan:
    """A push in world coordinates: theta (rad), distance d (m), p1 and p2 (m, shape (2,)),
    offset = |c - p1| (m) and the push height h (m)."""

    theta: float
    distance: float
    p1: np.ndarray
    p2: np.ndarray
    offset: float
    push_height: float

    def as_dict(self) -> dict:
        return {"theta": self.theta, "distance": self.distance, "p1": self.p1.tolist(), "p2": self.p2.tolist(),
                "offset": self.offset, "push_height": self.push_height}


def blockers(boxes: list[Box], push_height: float) -> list[Box]:
    """The boxes the finger would hit at push_height: the target and every box taller than it."""
    return [b for i, b in enumerate(boxes) if i == 0 or b.height > push_height]


def find_p1_offset(boxes: list[Box], theta: float, push_height: float,
                   config: SingulationConfig = SingulationConfig()) -> float:
    """Distance (m) from the target centre back along -u to the first free patch.

    Always finds one: beyond the table there is nothing to hit.
    """
    target = boxes[0]
    u = np.array([math.cos(theta), math.sin(theta)])
    reach = config.workspace_size * math.sqrt(2) + config.patch_size * 2
    offsets = config.p1_search_step * np.arange(int(reach / config.p1_search_step) + 2)
    half = config.patch_size * math.sqrt(2) / 2
    # Touching is allowed (clearance 0 accepts an overlap of exactly 0), overlapping is not.
    index = first_free_along_ray(np.array([target.x, target.y]), -u, offsets, theta, half, half,
                                 rectangles_of(blockers(boxes, push_height)), clearance=0.0)
    return float(offsets[index])


def plan_push(boxes: list[Box], theta: float, distance: float,
              config: SingulationConfig = SingulationConfig()) -> PushPlan:
    """The push of direction theta (rad) and distance d (m) on this scene (boxes[0] the target)."""
    target = boxes[0]
    push_height = target.half_height
    offset = find_p1_offset(boxes, theta, push_height, config)
    u = np.array([math.cos(theta), math.sin(theta)])
    centre = np.array([target.x, target.y])
    p1 = centre - offset * u
    p2 = centre + distance * u if config.p2_from == "target" else p1 + distance * u
    return PushPlan(float(theta), float(distance), p1, p2, offset, push_height)


def finger_lands_on_object(boxes: list[Box], plan: PushPlan, config: SingulationConfig = SingulationConfig()) -> bool:
    """True if the finger square at p1 overlaps a box it would hit: the 'invalid' ending.

    The p1 search makes this impossible in practice; the check stays as the code's safety net.
    """
    half = config.finger_size / 2
    return overlaps_any(plan.p1, plan.theta, half, half, rectangles_of(blockers(boxes, plan.push_height)))
