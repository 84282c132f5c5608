"""The normalised action a = (a0, a1) in [-1, 1]^2 and the push (theta, d) it means.

theta = pi * a0 (rad, world frame, measured from +x toward +y);
d = d_min + (a1 + 1) / 2 * (d_max - d_min) (m), with push_distance_range = (d_min, d_max).
"""

from __future__ import annotations

import math
import numbers
import reprlib

import numpy as np

from .config import SingulationConfig

ACTION_TOLERANCE = 1e-6
"""How far outside [-1, 1] an action may be (rounding) before it is rejected."""
_KIND_NAMES = {"b": "booleans", "U": "strings", "S": "bytes", "O": "not all real numbers", "c": "complex numbers"}
"""What the error message calls the values of a NumPy dtype kind that is not a number."""


def validate_action(action) -> np.ndarray:
    """Check an action and return it as a float64 array of shape (2,), clipped to [-1, 1].

    Raises ValueError for anything but two real numbers (None, strings and
    booleans included), the wrong shape, NaN or infinity, or values outside
    [-1, 1] by more than ACTION_TOLERANCE.
    """
    if action is None:
        raise ValueError("action must be two numbers (a0, a1) in [-1, 1], got None")
    try:
        a = np.asarray(action)
    except (TypeError, ValueError) as error:   # e.g. a ragged list
        raise ValueError(f"action must be two numbers (a0, a1), got {action!r}") from error
    # Only integer and floating arrays are numbers: NumPy would also turn "0.1" and True into floats.
    if a.dtype.kind == "O" and all(isinstance(x, numbers.Real) and not isinstance(x, bool) for x in a.flat):
        a = a.astype(float)
    if a.dtype.kind not in "iuf":
        what = _KIND_NAMES.get(a.dtype.kind, a.dtype.name)
        raise ValueError(f"action must be two numbers (a0, a1), got {reprlib.repr(action)} ({what})")
    a = a.astype(float)
    if a.shape != (2,):
        raise ValueError(f"action must have shape (2,), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a.tolist()}")
    if np.any(np.abs(a) > 1 + ACTION_TOLERANCE):
        raise ValueError(f"action must lie in [-1, 1]^2, got {a.tolist()}")
    return np.clip(a, -1.0, 1.0)


def action_to_push(action, config: SingulationConfig = SingulationConfig()) -> tuple[float, float]:
    """(theta in rad, d in m) of a normalised action (validated)."""
    return valid_action_to_push(validate_action(action), config)


def valid_action_to_push(action: np.ndarray, config: SingulationConfig = SingulationConfig()) -> tuple[float, float]:
    """``action_to_push`` of an action ``validate_action`` has already returned (float64 (2,)), unchecked."""
    a0, a1 = action
    d_min, d_max = config.push_distance_range
    return math.pi * a0, d_min + (a1 + 1) / 2 * (d_max - d_min)


def push_to_action(theta: float, distance: float, config: SingulationConfig = SingulationConfig()) -> np.ndarray:
    """The normalised action of a push; theta is wrapped to [-pi, pi], d clipped to the range.

    Returns float32 shape (2,).
    """
    d_min, d_max = config.push_distance_range
    a0 = math.remainder(theta, 2 * math.pi) / math.pi
    d = min(max(distance, d_min), d_max)
    a1 = 2 * (d - d_min) / (d_max - d_min) - 1 if d_max > d_min else 0.0
    return np.array([a0, a1], np.float32)
