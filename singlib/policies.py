"""Policies: anything with ``act(visual_state, info) -> action``; the random and heuristic ones.

visual_state: (128, 128) float32 V; info: the env's info dict (full state,
edge distances, ...); action: float32 (2,) in [-1, 1]^2. ``reset(seed)`` is
called at the start of every episode, so a random policy is reproducible per
episode, whatever ran before.

The learned policies and the factory ``make_policy`` (any policy by name) live
in ``singlib.agents``, above the learning code they need.
"""

from __future__ import annotations

import numpy as np

from .config import SingulationConfig
from .heuristics import es_action, les_action


class Policy:
    """The interface; ``name`` labels results."""

    name = "policy"

    def reset(self, seed: int | None = None) -> None:
        """Called before each episode with that episode's seed."""

    def act(self, visual_state: np.ndarray, info: dict) -> np.ndarray:
        raise NotImplementedError


class RandomPolicy(Policy):
    """Uniformly random pushes, a ~ U(-1, 1)^2 (the dataset's behaviour policy)."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, seed=None):
        if seed is not None:
            self.rng = np.random.default_rng([seed, 0x5EED])

    def act(self, visual_state, info):
        return self.rng.uniform(-1, 1, 2).astype(np.float32)


class HeuristicPolicy(Policy):
    """ES (local=False): toward the nearest pixel in the top 10 % of the global empty space map.
    LES (local=True): the same on a window of 1/4 of the table around the target."""

    def __init__(self, local: bool, config: SingulationConfig = SingulationConfig()):
        self.local = local
        self.config = config
        self.name = "les" if local else "es"

    def act(self, visual_state, info):
        return (les_action if self.local else es_action)(visual_state, self.config)


HEURISTIC_POLICIES = ("random", "es", "les")
"""The policies that need no trained model; ``singlib.agents.make_policy`` builds any policy by name."""
