"""Gymnasium wrappers that give other RL libraries the paper's actor input.

``LatentObservation(env)`` replaces the observation of a ``SingulationEnv`` by
what the paper's actor sees: the shipped autoencoder's latent of V,
standardised by the scaler saved with it, followed by the 4 edge distances, a
float32 vector of latent_dim + 4 = 260 numbers. A small MLP policy of any
library (Stable-Baselines3's ``MlpPolicy``, say) then learns at the speed of an
MLP instead of flattening a 128 x 128 image.

The vector is built by ``ActorInput``, the same code that computes the inputs
of the agents this library trains, so a policy trained here and a ``LearnedPolicy``
see identical numbers. It is computed from ``info`` (V and the edge distances
are always there), so the wrapped env may use any observation mode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .actor_input import ActorInput
from .agents import shipped_model
from .env import SingulationEnv
from .observation import codes_from_visual_state, observation_bounds


class LatentObservation(gym.Wrapper):
    """Observation = standardised autoencoder latent of V + edge distances, ``Box((latent_dim + 4,), float32)``.

    env: a ``SingulationEnv`` (or a wrapper of one). autoencoder_path: a file written by
    ``singlib train-ae``; default the shipped autoencoder. The latent part's bounds are infinite
    (a linear layer's output); the edge distances keep their real bounds.
    """

    def __init__(self, env: gym.Env, autoencoder_path=None):
        super().__init__(env)
        if not isinstance(env.unwrapped, SingulationEnv):
            raise ValueError(f"LatentObservation wraps a SingulationEnv, got {type(env.unwrapped).__name__}")
        self.actor_input = ActorInput(shipped_model("autoencoder") if autoencoder_path is None else autoencoder_path)
        latent_dim = self.actor_input.config.latent_dim
        edge_low, edge_high = observation_bounds(env.unwrapped.config)["edge_distances"]
        low = np.concatenate([np.full(latent_dim, -np.inf, np.float32), edge_low])
        high = np.concatenate([np.full(latent_dim, np.inf, np.float32), edge_high])
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def _latent(self, info: dict) -> np.ndarray:
        codes = codes_from_visual_state(info["visual_state"])[None]
        return self.actor_input(codes, np.asarray(info["edge_distances"])[None])[0]

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        return self._latent(info), info

    def step(self, action):
        _, reward, terminated, truncated, info = self.env.step(action)
        return self._latent(info), reward, terminated, truncated, info
