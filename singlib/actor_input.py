"""The actor's input: the autoencoder's standardised latent of V plus the 4 edge distances.

* ``ActorInput``: autoencoder file -> a function (codes (N, 128, 128) uint8, edges (N, 4)) -> float32 (N, L + 4).
* ``actor_inputs_per_state``: that input for every state of a dataset, cached beside the dataset, keyed on
  the digests of the autoencoder file and of the dataset's chunks, and checked against its own digest.
* ``heuristic_actions_per_state``: ES's and LES's full action (angle and distance) on every state of a dataset,
  cached the same way (the dataset stores only their angles): what behaviour cloning and DDPG+BC imitate.
* ``training_arrays``: the dataset relabelled for one reward scheme, in the form
  ``singlib.ddpg_training.train_ddpg`` takes.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from tqdm.auto import tqdm

from .autoencoder import encode, load_autoencoder
from .ddpg import IMITATION_KEY
from .device import resolve_device
from .files import atomic_save_npy, file_digest, verify_digest
from .heuristics import decide_both
from .observation import visual_state_from_codes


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


def _read_cache(path: Path, shape: tuple, what: str = "actor-input cache", nan_allowed: bool = False
                ) -> np.ndarray | None:
    """The cached array if it is intact (digest) and of the expected shape, float32 and finite (or NaN where
    ``nan_allowed``); else None."""
    try:
        verify_digest(path, what, "it is rebuilt now")
        cached = np.load(path, allow_pickle=False)
        finite = np.isfinite(cached) | (np.isnan(cached) if nan_allowed else False)
        if cached.shape != shape or cached.dtype != np.float32 or not finite.all():
            raise ValueError(f"{path}: {what} holds {cached.dtype} {cached.shape}, expected float32 "
                             f"{shape}, {'finite or NaN' if nan_allowed else 'finite'}")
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


HEURISTIC_INDEX = {"es": 0, "les": 1}
"""Where each heuristic's action sits on axis 1 of ``heuristic_actions_per_state``."""


def heuristic_actions_per_state(dataset, cache_dir=None, progress: bool = False) -> np.ndarray:
    """ES's and LES's normalised actions (a0, a1) on every state of a dataset: float32 (n_states, 2, 2), axis 1 in
    ``HEURISTIC_INDEX`` order, NaN on states without a visible target (the ends of episodes where it fell).

    The dataset keeps only the two angles (``es_theta``, ``les_theta``); the push distance needs the decision
    again, ``heuristics.decide_both`` on the stored V (its cost: docs/performance.md, "ES and LES"). Cached in
    ``cache_dir`` as
    ``heuristic_actions_<dataset digest>.npy`` with its digest, like ``actor_inputs_per_state``. The angles
    recomputed must equal the stored ones (ValueError otherwise: the dataset was made with another heuristic).
    """
    path = (Path(cache_dir) / f"heuristic_actions_{dataset.digest}.npy"
            if cache_dir is not None and dataset.digest else None)
    shape = (len(dataset.v), 2, 2)
    if path is not None and path.exists():
        cached = _read_cache(path, shape, "heuristic-action cache", nan_allowed=True)
        if cached is not None:
            return cached
    actions = np.full(shape, np.nan, np.float32)
    visible = np.flatnonzero(np.isfinite(dataset.es_theta))
    for i in tqdm(visible, desc="heuristic actions", unit="state", disable=not progress):
        es, les = decide_both(visual_state_from_codes(dataset.v[i]), dataset.config)
        actions[i] = es.action, les.action
        if not np.allclose([es.theta, les.theta], [dataset.es_theta[i], dataset.les_theta[i]], atol=1e-5):
            raise ValueError(f"state {i} of the dataset: ES/LES now decide angles {es.theta:.6f}/{les.theta:.6f}, "
                             f"the dataset stored {dataset.es_theta[i]:.6f}/{dataset.les_theta[i]:.6f}: it was "
                             "collected with another heuristic or world config; collect it again")
    if path is not None:
        atomic_save_npy(path, actions)
    return actions


def heuristic_actions(dataset, heuristic: str, cache_dir=None, progress: bool = False) -> np.ndarray:
    """'es' or 'les''s action on the state before every push of the dataset: float32 (N, 2)."""
    if heuristic not in HEURISTIC_INDEX:
        raise ValueError(f"the heuristic to imitate must be 'es' or 'les', got {heuristic!r}")
    actions = heuristic_actions_per_state(dataset, cache_dir, progress)[dataset.state, HEURISTIC_INDEX[heuristic]]
    if not np.isfinite(actions).all():
        raise ValueError("the dataset has a push from a state without a visible target: no heuristic action to "
                         "imitate there")
    return actions


def training_arrays(dataset, actor_input: ActorInput, scheme: str, cache_dir=None, imitation: str = "none",
                    progress: bool = False) -> dict:
    """The arrays ``train_ddpg`` takes, for one reward scheme; actor inputs are computed once per state.

    imitation: 'es' or 'les' adds ``heuristic_action`` (N, 2), that heuristic's action on each transition's
    state (``heuristic_actions_per_state``), for behaviour cloning and DDPG+BC; 'none' (default) does not."""
    per_state = actor_inputs_per_state(dataset, actor_input, cache_dir)
    extra = {} if imitation == "none" else {IMITATION_KEY: heuristic_actions(dataset, imitation, cache_dir, progress)}
    return {
        "actor_obs": per_state[dataset.state],
        "full_state": dataset.full_state[dataset.state],
        "action": dataset.action,
        "reward": dataset.rewards(scheme),
        # Max-steps transitions are time-limit cuts: done = False, so the target bootstraps through them.
        "done": dataset.done(),
        "next_actor_obs": per_state[dataset.next_state],
        "next_full_state": dataset.full_state[dataset.next_state],
        **extra,
    }
