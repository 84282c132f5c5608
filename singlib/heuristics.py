"""The empty-space heuristics ES and LES: push the target toward the emptiest nearby spot.

Idea (the paper's section IV-A, "Heuristic-based pushing policies"). If the
target is moved into empty space, empty space forms around it, which is what
singulation needs. "Empty" is measured by the **empty space map** (ESM), a
picture with, for every pixel, how far it is from the nearest obstacle and from
the edge of the table. It is built in stages, each a function below so a
notebook can show it:

1. ``obstacle_mask(V)``: the pixels where V == 1. The target (0.5) counts as
   free space: we want distances *from the obstacles*.
2. ``obstacle_contour(mask)`` / ``contour_image(mask)``: the set C of the
   obstacles' boundary pixels (OpenCV ``findContours``).
3. ``obstacle_distance_map(mask)``: the obstacle distance transform

       ODT(i, j) = min_{c in C} |[i, j]^T - c|      (pixels)

   i.e. how far each pixel centre is from the nearest boundary pixel centre.
4. ``limits_distance_map(shape)``: LDM(i, j), how far each pixel centre is from
   the border of the table (pixels), so that pushes do not leave the table.
5. ``empty_space_map(V)``:

       ESM(i, j) = min{ODT(i, j), LDM(i, j)},

   then every obstacle pixel is set to the map's minimum (an obstacle is never
   "empty", even deep inside it where the ODT is large), and the map is
   normalised to [0, 1] by its minimum and maximum.

The decision (``es_decision``, ``les_decision``, ``decide``):

* o = the target's centroid (mean row and column of the V == 0.5 pixels).
* **ES**: candidates = the pixels with ESM > 0.9 (the top 10 %).
  **LES**: the same but only on a square window around o whose area is 1/4 of
  the table, and with the threshold relative to the window's own maximum:
  candidates = window pixels with ESM > 0.9 x max(ESM on the window).
* p* = the candidate nearest o (ties: the first in row-major order). Taking
  the nearest of many good pixels, rather than the single best one, avoids
  long pushes toward a far-away pixel that is only a little emptier.
* theta = the direction o -> p* in the world frame, d = |p* - o| converted to
  metres and clipped to ``config.push_distance_range``; the action is
  ``push_to_action(theta, d)``.

Conventions (``singlib.observation``): images are indexed [row, col], the
column grows with +x and **the row grows with -y**, so an image step
(drow, dcol) is the world direction (dx, dy) = (dcol, -drow) and
theta = atan2(-drow, dcol). Maps are in pixels; only d is in metres
(``pixel_size = workspace_size / image_size`` per pixel).

Decisions singlib made (the authors' code differs: environment.md, "Deviations from the paper and from the
authors' code", the rows ESM resolution, contour and degenerate maps):

* Full resolution: the maps are computed on V itself (128 x 128), not on a
  2 x 2-pooled copy.
* The contour keeps **every** boundary pixel (``CHAIN_APPROX_NONE``). The code
  uses ``CHAIN_APPROX_SIMPLE``, which keeps only the ends of straight runs and
  so overestimates the ODT half-way along long edges. The boundary pixels are
  exactly the obstacle pixels with a 4-neighbour that is free or outside the
  image. The ODT is the exact Euclidean distance transform of the image whose
  contour pixels are 0 (``cv2.distanceTransform``, ``DIST_L2``,
  ``DIST_MASK_PRECISE``), which equals the paper's min over C. Its values are
  snapped to sqrt(integer), the exact distances, removing OpenCV's ~1e-6 px
  rounding noise so that the map does not depend on the image orientation.
* The LDM is symmetric: for pixel (r, c) of an n x n grid (its centre at
  (r + 0.5, c + 0.5) from the corner) LDM = min(r + 0.5, n - r - 0.5,
  c + 0.5, n - c - 0.5). The code's min(i, 193 - i, j, 193 - j) is off by half
  a pixel on two sides. With the symmetric form the ESM rotates exactly with V.
* LES window: the pixels whose centres lie in the closed square of side
  ``image_size * sqrt(window_fraction)`` pixels (64 px = 0.25 m by default)
  centred on o, cut at the image border. Because it is "centre inside the
  square" (the observation module's rule for boxes too) it is 64 or 65 pixels
  a side, depending on where o falls, and it rotates exactly with V. Pixels
  outside the window are not candidates; ``local_map`` shows them as 0.
* One distance range: d is clipped to ``push_distance_range`` (0.02-0.10 m),
  the same range the action uses (the code clips to 0.03-0.15 m first).

Degenerate scenes never crash (the code crashes or returns NaN on each); the
fallbacks used are listed in ``HeuristicDecision.fallbacks``:

* ``"no_obstacles"``: no obstacle pixel, so C is empty. The ODT is defined as
  +inf everywhere and the ESM is the normalised LDM: the rule then pushes
  toward the centre region of the table, as it should.
* ``"empty_window"`` (LES only): the window's maximum is 0 (every window pixel
  is an obstacle, e.g. a target whose centroid falls in clutter). LES falls
  back to the global ES decision.
* ``"flat_map"``: the ESM is constant (max == min, returned as all zeros), so
  no pixel beats the threshold. With a visible target this only happens on a
  grid of at most 2 x 2 (with obstacles, every free pixel, the target's
  included, has ESM > 0 = the obstacles' value; without, the LDM varies once
  n >= 3), but it is handled. The push goes **toward the table centre** with
  the minimum distance.
* ``"at_best_pixel"``: p* is within half a pixel of o (the target already sits
  at the best spot; d would be ~0 and theta would depend only on where o falls
  inside the pixel). Push **toward the table centre** (theta = the direction
  o -> image centre; theta = 0 if o is the centre) with the minimum distance.

Targets at the image border or partly outside it need nothing special: o is
the centroid of the target pixels that are visible, and the LES window is cut
at the border. A V without any target pixel raises ``ValueError``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .actions import push_to_action
from .config import HeuristicsConfig, SingulationConfig
from .observation import OBSTACLE, TABLE, TARGET, image_step_to_world

DEFAULT_THRESHOLD = HeuristicsConfig().threshold
"""ESM value (ES) or fraction of the window maximum (LES) a candidate must exceed (``HeuristicsConfig``)."""

DEFAULT_WINDOW_FRACTION = HeuristicsConfig().window_fraction
"""Area of the LES window as a fraction of the table's area (the paper's 1/4; ``HeuristicsConfig``)."""

AT_BEST_PIXEL_TOLERANCE = 0.5
"""|p* - o| (pixels) below which the target counts as already at the best pixel."""

NO_OBSTACLES = "no_obstacles"
EMPTY_WINDOW = "empty_window"
FLAT_MAP = "flat_map"
AT_BEST_PIXEL = "at_best_pixel"


# --------------------------------------------------------------------------- input checks
def validate_visual_state(V) -> np.ndarray:
    """Check a visual state and return it as a float array.

    V: (n, n) with values in {0 (table), 0.5 (target), 1 (obstacle)}.
    Raises ValueError naming the problem (not 2-D, not square, empty, NaN,
    other values).
    """
    try:
        v = np.asarray(V, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"visual state must be a numeric array, got {type(V).__name__}") from error
    if v.ndim != 2:
        raise ValueError(f"visual state must be 2-D, got ndim {v.ndim} (shape {v.shape})")
    if v.shape[0] != v.shape[1]:
        raise ValueError(f"visual state must be square, got shape {v.shape}")
    if v.size == 0:
        raise ValueError("visual state must not be empty")
    if np.isnan(v).any():
        raise ValueError("visual state contains NaN")
    valid = (v == TABLE) | (v == TARGET) | (v == OBSTACLE)
    if not valid.all():
        bad = np.unique(v[~valid])[:5]
        raise ValueError(f"visual state values must be 0, 0.5 or 1, got also {bad.tolist()}")
    return np.ascontiguousarray(v)               # OpenCV misreads Fortran-ordered views (np.rot90, .T)


def _validate_mask(mask) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got ndim {m.ndim} (shape {m.shape})")
    if m.size == 0:
        raise ValueError("mask must not be empty")
    if m.dtype != bool:
        if not np.isin(m, (0, 1)).all():
            raise ValueError("mask must be boolean (or 0/1)")
        m = m.astype(bool)
    return m


# --------------------------------------------------------------------------- the map, stage by stage
def obstacle_mask(V) -> np.ndarray:
    """The obstacle pixels, bool (n, n): V == 1. The target counts as free space."""
    return validate_visual_state(V) == OBSTACLE


def _contour_image(mask: np.ndarray) -> np.ndarray:
    contours, _ = cv2.findContours(np.ascontiguousarray(mask, dtype=np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    image = np.zeros(mask.shape, bool)
    if contours:
        points = np.concatenate(contours).reshape(-1, 2)
        image[points[:, 1], points[:, 0]] = True          # OpenCV points are (x = col, y = row)
    return image


def contour_image(mask) -> np.ndarray:
    """The contour C drawn as an image: bool, same shape as mask, True on every boundary pixel.

    A boundary pixel is an obstacle pixel with a 4-neighbour that is free or
    outside the image (OpenCV ``findContours``, ``RETR_LIST``, ``CHAIN_APPROX_NONE``).
    """
    return _contour_image(_validate_mask(mask))


def obstacle_contour(mask) -> np.ndarray:
    """The contour points C, int array (k, 2) of (row, col), each pixel once, in row-major order.

    Every boundary pixel is kept (``CHAIN_APPROX_NONE``), not only the ends of
    straight runs as in the authors' code, which would overestimate distances
    along long edges. k = 0 when there is no obstacle.
    """
    return np.argwhere(contour_image(mask))


def distance_to_contour(contour: np.ndarray) -> np.ndarray:
    """For every pixel, the Euclidean distance (pixels, float32) between its centre and the nearest True pixel
    of ``contour`` (bool (rows, cols)); +inf everywhere when ``contour`` is empty. OpenCV's exact distance
    transform (``cv2.distanceTransform``, ``DIST_MASK_PRECISE``), snapped to sqrt(integer)."""
    return _distance_to_contour(contour)


def _distance_to_contour(contour: np.ndarray) -> np.ndarray:
    if not contour.any():
        return np.full(contour.shape, np.inf, np.float32)
    # distanceTransform measures the distance to the nearest ZERO pixel: contour pixels must be 0.
    source = np.ascontiguousarray(np.where(contour, np.uint8(0), np.uint8(1)))
    distance = cv2.distanceTransform(source, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    # The squared distances are integers; OpenCV's are off by float rounding (~1e-6), which would make
    # the map depend on the image orientation. Snap them, so ODT = sqrt(integer) exactly.
    return np.sqrt(np.rint(distance * distance)).astype(np.float32)


def obstacle_distance_map(mask) -> np.ndarray:
    """ODT, float32 same shape as mask, in pixels.

    ODT(i, j) = min over contour pixels c of the Euclidean distance between
    the centres of pixel (i, j) and c; 0 on the contour, and also measured
    inside obstacles. With no obstacle at all (C empty) the ODT is +inf
    everywhere, so the ESM becomes the LDM.
    """
    return _distance_to_contour(contour_image(mask))


@functools.lru_cache(maxsize=16)
def _limits_distance_map(shape: tuple[int, int]) -> np.ndarray:
    rows, cols = shape
    r = np.arange(rows, dtype=np.float32) + 0.5
    c = np.arange(cols, dtype=np.float32) + 0.5
    ldm = np.minimum(np.minimum(r, rows - r)[:, None], np.minimum(c, cols - c)[None, :])
    ldm.setflags(write=False)
    return ldm


def limits_distance_map(shape) -> np.ndarray:
    """LDM, float32 of the given (rows, cols) shape, in pixels: distance of each pixel centre to the border.

    LDM(r, c) = min(r + 0.5, rows - r - 0.5, c + 0.5, cols - c - 0.5), symmetric
    (so 0.5 on the outermost pixels; the code's min(i, 193 - i, j, 193 - j) is
    not symmetric).
    """
    try:
        shape = tuple(int(s) for s in shape)
    except TypeError as error:
        raise ValueError(f"shape must be (rows, cols), got {shape!r}") from error
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"shape must be two positive integers (rows, cols), got {shape!r}")
    return _limits_distance_map(shape).copy()


def _normalise(esm: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    low = esm.min()
    esm[obstacles] = low
    high = esm.max()
    if not high > low:
        return np.zeros_like(esm)
    esm -= low
    esm /= high - low
    return esm


def _empty_space_map(v: np.ndarray) -> tuple[np.ndarray, bool]:
    """ESM of an already validated V, and whether V has any obstacle."""
    obstacles = v == OBSTACLE
    odt = _distance_to_contour(_contour_image(obstacles))
    esm = np.minimum(odt, _limits_distance_map(v.shape))
    return _normalise(esm, obstacles), bool(obstacles.any())


def empty_space_map(V) -> np.ndarray:
    """ESM, float32 (n, n) in [0, 1] (dimensionless).

    min(ODT, LDM), obstacle pixels set to the map's minimum, then min-max
    normalised. All zeros when the map is constant (e.g. everything is obstacle).
    """
    return _empty_space_map(validate_visual_state(V))[0]


def target_centroid(V) -> tuple[float, float]:
    """o = (row, col), in pixels (continuous, integers are pixel centres), of the V == 0.5 pixels.

    Raises ValueError if V has no target pixel.
    """
    return _target_centroid(validate_visual_state(V))


def _target_centroid(v: np.ndarray) -> tuple[float, float]:
    rows, cols = pixels_where(v == TARGET).T
    if rows.size == 0:
        raise ValueError("visual state has no target pixel (value 0.5): the target is not visible")
    return float(rows.mean()), float(cols.mean())


def pixels_where(mask: np.ndarray) -> np.ndarray:
    """The True pixels of a 2-D bool mask as int (k, 2) rows of (row, col), row-major: ``np.argwhere(mask)``.

    The same array (values, dtype, order) by way of the flat indices, faster than ``np.argwhere`` on a 128 x 128
    mask (NumPy's 2-D ``nonzero`` is slow; docs/performance.md, "ES and LES").
    """
    flat = np.flatnonzero(mask)
    pixels = np.empty((flat.size, 2), np.intp)
    np.divmod(flat, mask.shape[1], out=(pixels[:, 0], pixels[:, 1]))
    return pixels


def local_window(centroid, n: int, window_fraction: float = DEFAULT_WINDOW_FRACTION) -> tuple[int, int, int, int]:
    """The LES window on an n x n image as half-open pixel bounds (row0, row1, col0, col1).

    The pixels whose centres lie in the closed square of side
    n * sqrt(window_fraction) pixels centred on ``centroid`` (row, col), cut at
    the image border. May be empty only if the centroid is far outside the image.
    """
    half = n * math.sqrt(window_fraction) / 2
    bounds = []
    for centre in centroid:
        low = max(math.ceil(centre - half), 0)
        high = min(math.floor(centre + half) + 1, n)
        bounds += [low, max(high, low)]
    return tuple(bounds)


# --------------------------------------------------------------------------- the decision
@dataclass(frozen=True, eq=False)
class HeuristicDecision:
    """Everything ES / LES computed for one visual state (arrays are read-only).

    action: float32 (2,), the normalised action ``push_to_action(theta, distance)``.
    theta: push direction (rad, world frame, from +x toward +y).
    distance: push distance (m), clipped to ``push_distance_range``.
    distance_px: |p* - o| (pixels, not clipped); 0 when no candidate was found.
    centroid: o = (row, col) in pixels.
    best_pixel: p* = (row, col), or None when there was no candidate (``flat_map``).
    candidates: int (k, 2) of (row, col), row-major, the pixels above the threshold
        in the map that was finally used.
    esm: the global ESM, float32 (n, n) in [0, 1].
    local_map: LES only (else None): the ESM on the window, 0 outside it, float32 (n, n).
    window: LES only (else None): the window (row0, row1, col0, col1), half-open.
    local: True for LES.
    threshold: the threshold used (ES: ESM value; LES: fraction of the window max).
    fallbacks: the fallbacks used, in order (see the module docstring); () if none.
    """

    action: np.ndarray
    theta: float
    distance: float
    distance_px: float
    centroid: tuple[float, float]
    best_pixel: tuple[int, int] | None
    candidates: np.ndarray
    esm: np.ndarray
    local_map: np.ndarray | None
    window: tuple[int, int, int, int] | None
    local: bool
    threshold: float
    fallbacks: tuple[str, ...]

    @property
    def map(self) -> np.ndarray:
        """The map the candidates came from: local_map for LES (unless it fell back to ES), else esm."""
        return self.local_map if self.local and EMPTY_WINDOW not in self.fallbacks else self.esm


def nearest_candidate(candidates: np.ndarray, centroid: tuple[float, float]) -> tuple[tuple[int, int], float]:
    """p* and |p* - o|: the candidate (row, col) whose centre is nearest the centroid o, and that distance (pixels).

    candidates: int (k >= 1, 2) of (row, col) in row-major order (``np.argwhere``); ties go to the first.
    """
    delta = candidates - np.asarray(centroid)
    squared = np.einsum("ij,ij->i", delta, delta)
    index = int(np.argmin(squared))                  # argmin returns the first of equal values: row-major
    return (int(candidates[index, 0]), int(candidates[index, 1])), math.sqrt(squared[index])


def image_angle(start, end) -> float:
    """theta (rad, world frame, from +x toward +y) of the direction from pixel ``start`` to pixel ``end``.

    start, end: (row, col), continuous pixels. Rows grow with -y, so the image step (drow, dcol) is the
    world direction (dcol, -drow) (``observation.image_step_to_world``). 0.0 when the two coincide.
    """
    drow, dcol = end[0] - start[0], end[1] - start[1]
    if drow == 0 and dcol == 0:
        return 0.0
    dx, dy = image_step_to_world(drow, dcol)
    return math.atan2(dy, dx)


def _toward_centre(centroid: tuple[float, float], n: int) -> float:
    centre = (n - 1) / 2
    return image_angle(centroid, (centre, centre))


def _validated_map(V, config: SingulationConfig, threshold: float, window_fraction: float):
    """Step 1 of a decision, after checking the arguments: (v, target centroid, read-only ESM, has obstacles)."""
    v = validate_visual_state(V)
    n = v.shape[0]
    if n != config.image_size:
        raise ValueError(f"visual state is {n} x {n} but config.image_size is {config.image_size}")
    HeuristicsConfig(threshold=threshold, window_fraction=window_fraction)     # ValueError naming a bad one
    last = _last_map[0]
    if last is not None and np.array_equal(last[0], v):
        return last                                  # the same V as the call before: the same (read-only) map
    centroid = _target_centroid(v)
    esm, has_obstacles = _empty_space_map(v)
    esm.setflags(write=False)
    key = v.copy()                                   # v may be the caller's own array, which may change
    key.setflags(write=False)
    _last_map[0] = (key, centroid, esm, has_obstacles)
    return v, centroid, esm, has_obstacles


_last_map: list = [None]
"""The last ``_validated_map`` answer (v, centroid, ESM, has obstacles), all read-only. An evaluation decides
twice on every state (its record's ``decide_both``, then an ES or LES policy's own decision), and a shaped
reward a third time: the map, most of a decision's time, is then computed once. Kept as one tuple, so a reader
sees a matching V and map."""


def decide(V, local: bool = False, config: SingulationConfig = SingulationConfig(),
           threshold: float = DEFAULT_THRESHOLD, window_fraction: float = DEFAULT_WINDOW_FRACTION) -> HeuristicDecision:
    """The ES (local=False) or LES (local=True) decision for a visual state, with every diagnostic.

    V: (image_size, image_size) visual state over the whole table.
    threshold: in [0, 1); ES keeps pixels with ESM > threshold, LES pixels of the
        window with ESM > threshold x the window's maximum.
    window_fraction: in (0, 1], LES window area / table area.
    """
    shared = _validated_map(V, config, threshold, window_fraction)
    return _decide_on_map(*shared, local, config, threshold, window_fraction)


def decide_both(V, config: SingulationConfig = SingulationConfig(), threshold: float = DEFAULT_THRESHOLD,
                window_fraction: float = DEFAULT_WINDOW_FRACTION) -> tuple[HeuristicDecision, HeuristicDecision]:
    """(ES decision, LES decision) of one visual state, computing the empty space map once.

    The same as ``(decide(V, False, ...), decide(V, True, ...))`` -- the two share the (read-only) ESM --
    at about half the cost: the map is most of a decision's time.
    """
    shared = _validated_map(V, config, threshold, window_fraction)
    return tuple(_decide_on_map(*shared, local, config, threshold, window_fraction) for local in (False, True))


def _decide_on_map(v: np.ndarray, centroid, esm: np.ndarray, has_obstacles: bool, local: bool,
                   config: SingulationConfig, threshold: float, window_fraction: float) -> HeuristicDecision:
    """Steps 2-4 of a decision (candidates, nearest best pixel, action) on an already computed ESM."""
    n = v.shape[0]
    fallbacks = [] if has_obstacles else [NO_OBSTACLES]

    local_map = window = None
    candidates = None
    if local:
        window = local_window(centroid, n, window_fraction)
        r0, r1, c0, c1 = window
        local_map = np.zeros_like(esm)
        local_map[r0:r1, c0:c1] = esm[r0:r1, c0:c1]
        local_map.setflags(write=False)
        peak = local_map.max()
        if peak > 0:
            # The window's pixels above the level are the local map's (it is 0 outside the window), row-major.
            candidates = pixels_where(esm[r0:r1, c0:c1] > threshold * peak) + np.array([r0, c0])
        else:
            fallbacks.append(EMPTY_WINDOW)
    if candidates is None:
        candidates = pixels_where(esm > threshold)
    candidates.setflags(write=False)

    d_min = config.push_distance_range[0]
    if len(candidates) == 0:
        fallbacks.append(FLAT_MAP)
        best, distance_px = None, 0.0
        theta, distance = _toward_centre(centroid, n), d_min
    else:
        best, distance_px = nearest_candidate(candidates, centroid)
        if distance_px < AT_BEST_PIXEL_TOLERANCE:
            fallbacks.append(AT_BEST_PIXEL)
            theta, distance = _toward_centre(centroid, n), d_min
        else:
            theta = image_angle(centroid, best)
            distance = distance_px * config.pixel_size
    action = push_to_action(theta, distance, config)
    action.setflags(write=False)
    low, high = config.push_distance_range
    return HeuristicDecision(
        action=action, theta=float(theta) + 0.0, distance=float(min(max(distance, low), high)),
        distance_px=float(distance_px), centroid=centroid, best_pixel=best, candidates=candidates,
        esm=esm, local_map=local_map, window=window, local=bool(local), threshold=float(threshold),
        fallbacks=tuple(fallbacks))


def es_decision(V, config: SingulationConfig = SingulationConfig(), threshold: float = DEFAULT_THRESHOLD
                ) -> HeuristicDecision:
    """The ES decision with diagnostics (``decide(V, local=False)``)."""
    return decide(V, local=False, config=config, threshold=threshold)


def les_decision(V, config: SingulationConfig = SingulationConfig(), threshold: float = DEFAULT_THRESHOLD,
                 window_fraction: float = DEFAULT_WINDOW_FRACTION) -> HeuristicDecision:
    """The LES decision with diagnostics (``decide(V, local=True)``)."""
    return decide(V, local=True, config=config, threshold=threshold, window_fraction=window_fraction)


def es_action(V, config: SingulationConfig = SingulationConfig(), threshold: float = DEFAULT_THRESHOLD) -> np.ndarray:
    """The Empty Space policy: normalised action, float32 (2,), for a visual state V."""
    return es_decision(V, config, threshold).action.copy()


def les_action(V, config: SingulationConfig = SingulationConfig(), threshold: float = DEFAULT_THRESHOLD,
               window_fraction: float = DEFAULT_WINDOW_FRACTION) -> np.ndarray:
    """The Local Empty Space policy: normalised action, float32 (2,), for a visual state V."""
    return les_decision(V, config, threshold, window_fraction).action.copy()
