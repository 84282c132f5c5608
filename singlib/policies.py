"""Policies: anything with ``act(visual_state, info) -> action``.

visual_state: (128, 128) float32 V; info: the env's info dict (full state,
edge distances, ...); action: float32 (2,) in [-1, 1]^2. ``reset(seed)`` is
called at the start of every episode, so a random policy is reproducible per
episode, whatever ran before.
"""

from __future__ import annotations

from pathlib import Path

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
LEARNED_POLICIES = ("rl", "rl-es", "rl-les")
POLICY_NAMES = (*HEURISTIC_POLICIES, *LEARNED_POLICIES)


class ModelNotFoundError(FileNotFoundError):
    """A learned policy was asked for but no trained model exists (yet)."""


def make_policy(name: str, config: SingulationConfig = SingulationConfig(), seed: int = 0,
                model: str | None = None) -> Policy:
    """A policy by name: 'random', 'es', 'les', or a learned 'rl', 'rl-es', 'rl-les' (from ``model``)."""
    if name == "random":
        return RandomPolicy(seed)
    if name in ("es", "les"):
        return HeuristicPolicy(name == "les", config)
    if name in LEARNED_POLICIES:
        from .learning import LearnedPolicy, shipped_model

        path = Path(model) if model else shipped_model(name)
        if not path.exists():
            raise ModelNotFoundError(f"no trained model for policy {name!r} at {path}: train one with "
                                     "`singlib train` and pass --model, or regenerate the shipped ones")
        return LearnedPolicy.load(path, name=name)
    raise ValueError(f"unknown policy {name!r}; choose from {list(POLICY_NAMES)}")
