"""The actor's input: the autoencoder's standardised latent of V plus the 4 edge distances.

* ``ActorInput``: autoencoder file -> a function (codes (N, 128, 128) uint8, edges (N, 4)) -> float32 (N, L + 4).
* ``actor_inputs_per_state``: that input for every state of a dataset, cached beside the dataset.
* ``training_arrays``: the dataset relabelled for one reward scheme, in the form ``singlib.ddpg.train_ddpg`` takes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .autoencoder import encode, load_autoencoder
from .device import resolve_device
from .files import atomic_save_npy, file_digest


class ActorInput:
    """Turns visual states into the actor's input: standardised latent (L) + 4 edge distances -> (L + 4,)."""

    def __init__(self, autoencoder_path, device="cpu"):
        self.path = Path(autoencoder_path)
        self.model, self.scaler, self.config, self.extra = load_autoencoder(self.path)
        self.model.to(resolve_device(device))          # encode() feeds the model on its device

    def __call__(self, codes: np.ndarray, edge_distances: np.ndarray) -> np.ndarray:
        """codes (N, 128, 128) uint8 and edges (N, 4) -> float32 (N, L + 4)."""
        latents = self.scaler.transform(encode(self.model, codes))
        return np.concatenate([latents, np.asarray(edge_distances, np.float32)], axis=1).astype(np.float32)


def actor_inputs_per_state(dataset, actor_input: ActorInput, cache_dir=None) -> np.ndarray:
    """The actor's input for every state of a dataset, float32 (n_states, L + 4).

    Encoding ~120 000 images takes a couple of minutes, and all agents trained
    with one autoencoder share the result, so it is cached in ``cache_dir`` as
    ``actor_inputs_<autoencoder digest>_<n states>.npy`` (written atomically).
    """
    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / f"actor_inputs_{file_digest(actor_input.path)}_{len(dataset.v)}.npy"
        if path.exists():
            cached = np.load(path)
            if cached.shape[0] == len(dataset.v):
                return cached
    per_state = actor_input(dataset.v, dataset.full_state[:, -4:])
    if path is not None:
        atomic_save_npy(path, per_state)
    return per_state


def training_arrays(dataset, actor_input: ActorInput, scheme: str, cache_dir=None) -> dict:
    """The arrays ``train_ddpg`` takes, for one reward scheme; actor inputs are computed once per state."""
    per_state = actor_inputs_per_state(dataset, actor_input, cache_dir)
    return {
        "actor_obs": per_state[dataset.state],
        "full_state": dataset.full_state[dataset.state],
        "action": dataset.action,
        "reward": dataset.rewards(scheme),
        # Max-steps transitions are time-limit cuts: done = False, so the target bootstraps through them.
        "done": dataset.done(),
        "next_actor_obs": per_state[dataset.next_state],
        "next_full_state": dataset.full_state[dataset.next_state],
    }
