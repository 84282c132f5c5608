"""The actor's input: the autoencoder's standardised latent of V plus the 4 edge distances.

* ``ActorInput``: autoencoder file -> a function (codes (N, 128, 128) uint8, edges (N, 4)) -> float32 (N, L + 4).
* ``actor_inputs_per_state``: that input for every state of a dataset, cached beside the dataset, keyed on
  the digests of the autoencoder file and of the dataset's chunks, and checked against its own digest.
* ``training_arrays``: the dataset relabelled for one reward scheme, in the form ``singlib.ddpg.train_ddpg`` takes.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .autoencoder import encode, load_autoencoder
from .device import resolve_device
from .files import atomic_save_npy, file_digest, verify_digest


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


def cache_path(dataset, actor_input: ActorInput, cache_dir) -> Path:
    """``cache_dir/actor_inputs_<autoencoder digest>_<dataset digest>.npy``: a new autoencoder file or other
    chunks give another name, so a stale cache is never read."""
    return Path(cache_dir) / f"actor_inputs_{file_digest(actor_input.path)}_{dataset.digest}.npy"


def _read_cache(path: Path, shape: tuple) -> np.ndarray | None:
    """The cached array if it is intact (digest) and of the expected shape, float32 and finite; else None."""
    try:
        verify_digest(path, "actor-input cache", "it is rebuilt now")
        cached = np.load(path, allow_pickle=False)
        if cached.shape != shape or cached.dtype != np.float32 or not np.isfinite(cached).all():
            raise ValueError(f"{path}: actor-input cache holds {cached.dtype} {cached.shape}, expected float32 "
                             f"{shape}, finite")
        return cached
    except (OSError, ValueError, EOFError) as error:
        warnings.warn(f"{error} -- rebuilding it", stacklevel=3)
        return None


def actor_inputs_per_state(dataset, actor_input: ActorInput, cache_dir=None) -> np.ndarray:
    """The actor's input for every state of a dataset, float32 (n_states, L + 4).

    Encoding ~120 000 images takes a couple of minutes, and all agents trained
    with one autoencoder share the result, so it is cached in ``cache_dir``
    (``cache_path``; written atomically with its digest). A cache that does not
    match its digest, or is of the wrong shape, is rebuilt with a warning. A
    dataset made in memory (``dataset.digest`` empty) is never cached.
    """
    path = cache_path(dataset, actor_input, cache_dir) if cache_dir is not None and dataset.digest else None
    if path is not None and path.exists():
        cached = _read_cache(path, (len(dataset.v), actor_input.scaler.mean.shape[0] + 4))
        if cached is not None:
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
