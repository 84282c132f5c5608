"""The paper's rewards (SPEC 5), as plain functions of (state before the push, action, ending).

RL (``"sparse"``): +1 singulated, -1 fell, otherwise -1 / T_max. Invalid and
max-steps pushes get the ordinary step reward. Because a reward depends only on
these three things, a stored dataset can be relabelled without re-simulating.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .config import SingulationConfig

REWARD_SCHEMES = ("sparse",)

RewardFunction = Callable[[np.ndarray, np.ndarray, "str | None"], float]
"""reward(visual_state_before (n, n) float32, action (2,), terminal) -> float."""


def sparse_reward(terminal: str | None, max_steps: int) -> float:
    """The vanilla RL reward of one push given how it ended (see ``singlib.terminal``)."""
    if terminal == "singulated":
        return 1.0
    if terminal == "fell":
        return -1.0
    return -1.0 / max_steps


def reward_function(scheme: str, config: SingulationConfig = SingulationConfig()) -> RewardFunction:
    """The reward function of a scheme name; ValueError for an unknown name."""
    if scheme == "sparse":
        return lambda visual_state, action, terminal: sparse_reward(terminal, config.max_steps)
    raise ValueError(f"reward must be one of {REWARD_SCHEMES}, got {scheme!r}")
