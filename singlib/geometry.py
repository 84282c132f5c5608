"""Boxes and their footprints: corners, overlap depth and exact distances.

A box is described by its centre (x, y) on the table, its yaw and its
**half-extents** (half-length along its own x axis, half-width, half-height),
all in metres and radians. Every object rests on the table, so its centre
height is its half-height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely


@dataclass(frozen=True)
class Box:
    """A box resting on the table.

    x, y: centre (m, world frame); yaw: rotation about z (rad);
    half_length >= half_width > 0 and half_height > 0 (m) are HALF-extents.
    """

    x: float
    y: float
    yaw: float
    half_length: float
    half_width: float
    half_height: float

    @property
    def height(self) -> float:
        """Full height (m)."""
        return 2 * self.half_height

    def corners(self) -> np.ndarray:
        """Footprint corners, shape (4, 2), metres, counter-clockwise."""
        return box_corners(np.array([[self.x, self.y, self.yaw]]),
                           np.array([[self.half_length, self.half_width]]))[0]

    def moved(self, x: float, y: float, yaw: float) -> Box:
        """The same box at another pose."""
        return Box(float(x), float(y), float(yaw), self.half_length, self.half_width, self.half_height)


def box_corners(poses: np.ndarray, half_sizes: np.ndarray) -> np.ndarray:
    """Corners of many footprints.

    poses: (n, 3) rows (x, y, yaw); half_sizes: (n, 2) rows (half-length, half-width).
    Returns (n, 4, 2) corners, counter-clockwise, in the same units as the input.
    """
    poses = np.asarray(poses, dtype=float)
    half_sizes = np.asarray(half_sizes, dtype=float)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)  # CCW
    local = local[None] * half_sizes[:, None, :]                            # (n, 4, 2)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)      # (n, 2, 2)
    return np.einsum("nij,nkj->nki", rot, local) + poses[:, None, :2]


def corners_of(boxes: list[Box]) -> np.ndarray:
    """Footprint corners of a list of boxes, shape (len(boxes), 4, 2), metres."""
    if not boxes:
        return np.empty((0, 4, 2))
    return box_corners(np.array([[b.x, b.y, b.yaw] for b in boxes]),
                       np.array([[b.half_length, b.half_width] for b in boxes]))


def rectangles_of(boxes: list[Box]) -> np.ndarray:
    """Footprints as rows (x, y, yaw, half-length, half-width), shape (len(boxes), 5)."""
    return np.array([[b.x, b.y, b.yaw, b.half_length, b.half_width] for b in boxes], dtype=float).reshape(-1, 5)


def penetration_depths(rects_a: np.ndarray, rects_b: np.ndarray) -> np.ndarray:
    """Overlap depth of every rectangle in a with every rectangle in b.

    rects_a: (k, 5), rects_b: (n, 5), rows (x, y, yaw, half-length, half-width).
    Returns (k, n): by the separating axis theorem, the shortest move along one
    of the four edge normals that separates the two (on each axis: the two
    projected half-widths minus the projected centre distance; then the
    minimum over axes). Positive = overlapping that deeply; zero or negative =
    apart (touching at 0; a negative value is a lower bound on the gap).
    """
    # One contiguous row per field (x, y, yaw, half-length, half-width): NumPy broadcasts contiguous rows several
    # times faster than strided columns, and every element is computed alike either way.
    ax, ay, ayaw, la, wa = (row[:, None] for row in np.asarray(rects_a, dtype=float).reshape(-1, 5).T.copy())
    bx, by, byaw, lb, wb = (row[None, :] for row in np.asarray(rects_b, dtype=float).reshape(-1, 5).T.copy())
    ca, sa = np.cos(ayaw), np.sin(ayaw)                                # a's length axis (ca, sa), (k, 1)
    cb, sb = np.cos(byaw), np.sin(byaw)                                # b's length axis, (1, n)
    dx = bx - ax                                                       # centre to centre, (k, n)
    dy = by - ay
    cos_ab = np.abs(ca * cb + sa * sb)      # |cos| and |sin| of the angle between the two boxes
    sin_ab = np.abs(sa * cb - ca * sb)
    # On each axis: half-width of a's projection + half-width of b's - distance of the projected centres.
    on_a_length = la + lb * cos_ab + wb * sin_ab - np.abs(dx * ca + dy * sa)
    on_a_width = wa + lb * sin_ab + wb * cos_ab - np.abs(dy * ca - dx * sa)
    on_b_length = lb + la * cos_ab + wa * sin_ab - np.abs(dx * cb + dy * sb)
    on_b_width = wb + la * sin_ab + wa * cos_ab - np.abs(dy * cb - dx * sb)
    return np.minimum(np.minimum(on_a_length, on_a_width), np.minimum(on_b_length, on_b_width))


def first_free_along_ray(start: np.ndarray, direction: np.ndarray, distances: np.ndarray, yaw: float,
                         half_length: float, half_width: float, obstacles: np.ndarray,
                         clearance: float = 0.0) -> int | None:
    """Slide a rectangle along a ray and return the index of the first free spot, or None.

    The rectangle (half_length, half_width, turned by yaw) is centred at
    start + distances[i] * direction for increasing i; a spot is free when its
    SAT overlap with every rectangle in ``obstacles`` (rows as in
    ``penetration_depths``) is <= -clearance.

    The spots are walked one at a time in plain Python, each stopping at its first obstacle that overlaps: most
    spots near the start overlap the obstacle that stopped the spot before (tested first), and the first free
    spot is usually reached after a dozen. Each overlap is ``penetration_depths``' arithmetic, term by term and
    in the same order, on the same doubles (Python floats round as NumPy's float64 does), so the answer is the
    one ``penetration_depths`` gives (tests/test_geometry.py); what depends only on the two shapes (the angle
    between them, the projected half-widths) is computed once per obstacle.
    """
    distances = np.asarray(distances, dtype=float)
    if len(distances) == 0:
        return None
    if len(obstacles) == 0:
        return 0
    bx, by, byaw, lb, wb = np.asarray(obstacles, dtype=float).reshape(-1, 5).T.copy()
    yaws = np.full(1, yaw, dtype=float)
    ca, sa = float(np.cos(yaws)[0]), float(np.sin(yaws)[0])           # the mover's axis, by NumPy's cos and sin
    cb, sb = np.cos(byaw), np.sin(byaw)
    la, wa = float(half_length), float(half_width)
    cos_ab, sin_ab = np.abs(ca * cb + sa * sb), np.abs(sa * cb - ca * sb)
    # Per obstacle: its centre, its axis and the four sums of projected half-widths of penetration_depths.
    rows = list(zip(bx.tolist(), by.tolist(), cb.tolist(), sb.tolist(),
                    (la + lb * cos_ab + wb * sin_ab).tolist(), (wa + lb * sin_ab + wb * cos_ab).tolist(),
                    (lb + la * cos_ab + wa * sin_ab).tolist(), (wb + la * sin_ab + wa * cos_ab).tolist(),
                    strict=True))
    limit = -clearance
    (sx, sy), (ux, uy) = np.asarray(start, dtype=float).tolist(), np.asarray(direction, dtype=float).tolist()

    def overlaps(cx: float, cy: float, row: tuple) -> bool:
        """The rectangle at (cx, cy) overlaps this obstacle by more than -clearance on all four axes."""
        ox, oy, cos_b, sin_b, on_a_length, on_a_width, on_b_length, on_b_width = row
        dx, dy = ox - cx, oy - cy
        return (on_a_length - abs(dx * ca + dy * sa) > limit and on_a_width - abs(dy * ca - dx * sa) > limit
                and on_b_length - abs(dx * cos_b + dy * sin_b) > limit
                and on_b_width - abs(dy * cos_b - dx * sin_b) > limit)

    last = 0                                                           # the obstacle that stopped the last spot
    for index, distance in enumerate(distances.tolist()):
        cx, cy = sx + distance * ux, sy + distance * uy
        if overlaps(cx, cy, rows[last]):
            continue
        hit = next((j for j, row in enumerate(rows) if j != last and overlaps(cx, cy, row)), None)
        if hit is None:
            return index
        last = hit
    return None


def overlaps_any(centre, yaw: float, half_length: float, half_width: float, obstacles: np.ndarray,
                 clearance: float = 0.0) -> bool:
    """Whether the rectangle (half_length, half_width, turned by yaw, centred at ``centre`` (2,)) overlaps some
    rectangle of ``obstacles`` (rows as in ``penetration_depths``) by more than -clearance: a
    ``penetration_depths`` > -clearance, decided as ``first_free_along_ray`` decides a spot."""
    return first_free_along_ray(np.asarray(centre, dtype=float), np.zeros(2), np.zeros(1), yaw, half_length,
                                half_width, obstacles, clearance) is None


def footprint_polygons(boxes: list[Box]) -> np.ndarray:
    """Shapely polygons of the footprints, an object array of length len(boxes)."""
    if not boxes:
        return np.empty(0, dtype=object)
    return shapely.polygons(corners_of(boxes))


def footprint_distances(target: Box, others: list[Box]) -> np.ndarray:
    """Exact Euclidean distance (m) from the target's footprint to each other footprint.

    Zero when they touch or overlap. Shape (len(others),). A push step asks twice for the same boxes (the end
    test, then the full state): the last answer is kept and handed out again, as a new array.
    """
    if not others:
        return np.empty(0)
    key = (target, *others)
    if _last_distances[0] != key:
        polygons = footprint_polygons([target, *list(others)])
        _last_distances[:] = [key, shapely.distance(polygons[0], polygons[1:])]
    return _last_distances[1].copy()


_last_distances: list = [None, None]
"""The boxes (target first) and the answer of the last ``footprint_distances`` call."""


def effective_friction_radius(half_length: float, half_width: float) -> float:
    """Mean distance (m) of a rectangle's area from its centre.

    A box pressing on the table with uniform pressure and spinning about its
    centre feels a friction torque mu * m * g * r_eff with this r_eff. For half
    sides a, b and half-diagonal d the mean of sqrt(x^2 + y^2) over the area is
    (d + a^2 / (2 b) ln((b + d) / a) + b^2 / (2 a) ln((a + d) / b)) / 3.
    """
    a, b = float(half_length), float(half_width)
    d = math.hypot(a, b)
    return (d + a * a / (2 * b) * math.log((b + d) / a) + b * b / (2 * a) * math.log((a + d) / b)) / 3
