"""The learning pipeline glued together: dataset -> autoencoder -> three DDPG agents -> policies.

* ``train_autoencoder_on_dataset``: V images of the dataset's states, split by
  episode (held-out scenes), the cross-entropy autoencoder, per-class IoU on the
  held-out scenes, a latent scaler fitted on the training images only.
* ``training_arrays``: the dataset relabelled for one reward ("sparse", "es",
  "les") in the form ``singlib.ddpg.train_ddpg`` takes, with the actor's input
  (standardised latent + 4 edge distances) computed once per state.
* ``train_agent``: one agent, choosing its checkpoint by the success rate on
  *validation* scenes (never the evaluation scenes).
* ``LearnedPolicy``: autoencoder + scaler + actor as a policy ``act(V, info)``.

The reward schemes map to the paper's agents: sparse -> RL, es -> RL-ES, les -> RL-LES.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from .config import SingulationConfig
from .dataset import load_dataset
from .observation import codes_from_visual_state
from .policies import Policy

MODEL_DIR = Path(__file__).parent / "models"
"""Where the shipped models live (inside the package)."""
SCHEME_OF_POLICY = {"rl": "sparse", "rl-es": "es", "rl-les": "les"}
POLICY_OF_SCHEME = {v: k for k, v in SCHEME_OF_POLICY.items()}


def shipped_model(name: str) -> Path:
    """Path of a shipped model: 'autoencoder' or a policy name 'rl', 'rl-es', 'rl-les'."""
    return MODEL_DIR / ("autoencoder.pt" if name == "autoencoder" else f"actor_{name}.pt")


def file_digest(path: str | Path) -> str:
    """A short SHA-256 of a file's bytes: ties an actor to the autoencoder it was trained with."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _state_episodes(dataset) -> np.ndarray:
    episodes = np.full(len(dataset.v), -1, np.int64)
    episodes[dataset.state] = dataset.episode
    episodes[dataset.next_state] = dataset.episode
    return episodes


def train_autoencoder_on_dataset(dataset_dir, out_path, max_images: int = 30000, ae_config=None,
                                 progress: bool = True) -> dict:
    """Train the autoencoder on up to ``max_images`` states of a dataset; save model + scaler to out_path.

    Images are taken by whole episodes (a seeded draw), then split by episode
    into training and held-out scenes. Returns a report: images, IoU per class
    on the held-out scenes, dead latent units, the history, seconds.
    """
    from .autoencoder import (AutoencoderConfig, LatentScaler, dead_units, encode, iou_per_class,
                              save_autoencoder, split_train_val, train_autoencoder)

    config = ae_config or AutoencoderConfig()
    start = time.perf_counter()
    dataset = load_dataset(dataset_dir)
    episodes = _state_episodes(dataset)
    rng = np.random.default_rng([config.seed, 11])
    chosen, count = [], 0
    sizes = np.bincount(episodes[episodes >= 0])
    for e in rng.permutation(np.flatnonzero(sizes)):
        if count + sizes[e] > max_images and chosen:
            break
        chosen.append(e)
        count += sizes[e]
    keep = np.isin(episodes, chosen)
    codes, groups = dataset.v[keep], episodes[keep]
    codes_train, codes_val = split_train_val(codes, config, groups=groups)
    model, history = train_autoencoder(codes_train, codes_val, config, progress=progress)
    latents = encode(model, codes_train)
    scaler = LatentScaler.fit(latents)
    iou = iou_per_class(model, codes_val)
    dead = int(dead_units(latents).sum())
    report = {"dataset": str(dataset_dir), "images_train": len(codes_train), "images_val": len(codes_val),
              "iou_val": iou, "dead_units": dead, "latent_dim": config.latent_dim, "history": history,
              "seconds": time.perf_counter() - start}
    save_autoencoder(out_path, model, scaler, config, extra=report)
    return report


class ActorInput:
    """Turns visual states into the actor's input: standardised latent (L) + 4 edge distances -> (L + 4,)."""

    def __init__(self, autoencoder_path):
        from .autoencoder import load_autoencoder

        self.path = Path(autoencoder_path)
        self.model, self.scaler, self.config, self.extra = load_autoencoder(self.path)

    def __call__(self, codes: np.ndarray, edge_distances: np.ndarray) -> np.ndarray:
        """codes (N, 128, 128) uint8 and edges (N, 4) -> float32 (N, L + 4)."""
        from .autoencoder import encode

        latents = self.scaler.transform(encode(self.model, codes))
        return np.concatenate([latents, np.asarray(edge_distances, np.float32)], axis=1).astype(np.float32)


def actor_inputs_per_state(dataset, actor_input: ActorInput, cache_dir=None) -> np.ndarray:
    """The actor's input for every state of a dataset, float32 (n_states, L + 4).

    Encoding ~120 000 images takes a couple of minutes, and all agents trained
    with one autoencoder share the result, so it is cached in ``cache_dir`` as
    ``actor_inputs_<autoencoder digest>_<n states>.npy`` (written atomically).
    """
    import os

    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / f"actor_inputs_{file_digest(actor_input.path)}_{len(dataset.v)}.npy"
        if path.exists():
            cached = np.load(path)
            if cached.shape[0] == len(dataset.v):
                return cached
    per_state = actor_input(dataset.v, dataset.full_state[:, -4:])
    if path is not None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.save(f, per_state)
        os.replace(tmp, path)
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


class LearnedPolicy(Policy):
    """A trained actor behind the autoencoder: V -> latent -> standardised -> + edges -> actor -> action."""

    def __init__(self, actor, actor_input: ActorInput, name: str = "rl"):
        self.actor = actor
        self.actor_input = actor_input
        self.name = name

    @classmethod
    def load(cls, actor_path, autoencoder_path=None, name: str = "rl") -> LearnedPolicy:
        """From files; the autoencoder defaults to the one the actor file names, else the shipped one."""
        from .ddpg import load_actor

        actor, _, extra = load_actor(actor_path)
        if autoencoder_path is None:
            recorded = extra.get("autoencoder_path")
            autoencoder_path = recorded if recorded and Path(recorded).exists() else shipped_model("autoencoder")
        actor_input = ActorInput(autoencoder_path)
        expected = extra.get("autoencoder_digest")
        if expected and expected != file_digest(autoencoder_path):
            raise ValueError(f"actor {actor_path} was trained with another autoencoder than {autoencoder_path} "
                             f"(digest {expected}); pass the matching --autoencoder")
        return cls(actor, actor_input, name)

    def act(self, visual_state, info):
        codes = codes_from_visual_state(visual_state)[None]
        obs = self.actor_input(codes, np.asarray(info["edge_distances"])[None])
        return self.actor.act(obs[0])


def validation_callback(actor_input: ActorInput, scenes: int = 50, seed: int = 1,
                        config: SingulationConfig | None = None):
    """``validate(agent, epoch)``: the agent's success rate on ``scenes`` validation scenes (one process)."""
    from .env import SingulationEnv
    from .evaluation import run_episode, scene_seeds

    env = SingulationEnv(config or SingulationConfig())
    seeds = scene_seeds("validation", scenes, seed)

    def validate(agent, epoch) -> float:
        policy = LearnedPolicy(agent.actor, actor_input)
        wins = sum(run_episode(env, policy, s, record_heuristics=False)["terminal"] == "singulated" for s in seeds)
        return wins / len(seeds)

    return validate


def train_agent(dataset_dir, autoencoder_path, scheme: str, out_dir, seed: int = 0, ddpg_overrides: dict | None = None,
                validation_scenes: int = 50, progress: bool = True) -> dict:
    """Train one agent (reward ``scheme``) and write out_dir/{last,best}.pt, log.csv, config.json, actor.pt.

    Resumes from out_dir/last.pt. Returns a report with the best epoch and its validation success.
    """
    from .ddpg import DDPGConfig, load_agent, save_actor, train_ddpg

    if scheme not in POLICY_OF_SCHEME:
        raise ValueError(f"reward must be one of {sorted(POLICY_OF_SCHEME)}, got {scheme!r}")
    start = time.perf_counter()
    actor_input = ActorInput(autoencoder_path)
    dataset = load_dataset(dataset_dir)
    data = training_arrays(dataset, actor_input, scheme, cache_dir=dataset_dir)
    config = DDPGConfig(**{"actor_dim": data["actor_obs"].shape[1], "seed": seed, **(ddpg_overrides or {})})
    out_dir = Path(out_dir)
    validate = validation_callback(actor_input, validation_scenes) if validation_scenes else None
    _, history = train_ddpg(data, config, validate=validate, checkpoint_dir=out_dir, progress=progress)
    best = load_agent(out_dir / "best.pt")
    scores = history["validation"]
    best_epoch = int(best.extra.get("epoch", len(scores)))
    report = {"reward": scheme, "policy": POLICY_OF_SCHEME[scheme], "seed": seed, "best_epoch": best_epoch,
              "best_validation": best.extra.get("validation", math.nan), "validation_scenes": validation_scenes,
              "epochs": config.epochs, "transitions": len(dataset), "dataset": str(dataset_dir),
              "autoencoder_path": str(autoencoder_path), "autoencoder_digest": file_digest(autoencoder_path),
              # Training time over every (resumed) invocation, from the per-epoch log; this call's own time apart.
              "seconds": float(np.nansum(history["seconds"])), "call_seconds": time.perf_counter() - start}
    save_actor(out_dir / "actor.pt", best, extra=report)
    (out_dir / "report.json").write_text(json.dumps(report, indent=1))
    return report


def _train_job(job: dict) -> dict:
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)  # one thread a process: two torch threads on two cores stall 10-40x
    return train_agent(progress=False, **job)


def train_many(dataset_dir, autoencoder_path, out_dir, rewards=("sparse", "es", "les"), seeds=(0, 1, 2),
               workers: int = 2, ddpg_overrides: dict | None = None, validation_scenes: int = 50,
               progress: bool = True) -> list[dict]:
    """Train an agent for every (reward, seed), ``workers`` at a time; each resumes from its own checkpoint.

    Agents go to out_dir/<policy>_seed<seed>/. The encoded states are computed
    once here, before the workers start, so they all read the cache.
    Returns the reports in (reward, seed) order.
    """
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from multiprocessing import get_context

    from tqdm.auto import tqdm

    actor_inputs_per_state(load_dataset(dataset_dir), ActorInput(autoencoder_path), cache_dir=dataset_dir)
    jobs = [{"dataset_dir": str(dataset_dir), "autoencoder_path": str(autoencoder_path), "scheme": r,
             "out_dir": str(Path(out_dir) / f"{POLICY_OF_SCHEME[r]}_seed{s}"), "seed": s,
             "ddpg_overrides": ddpg_overrides, "validation_scenes": validation_scenes}
            for r in rewards for s in seeds]
    reports = {}
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_train_job, job): i for i, job in enumerate(jobs)}
        for future in tqdm(as_completed(futures), total=len(jobs), desc="agents", disable=not progress):
            reports[futures[future]] = future.result()
    return [reports[i] for i in range(len(jobs))]


def ship_models(autoencoder_path, actors: dict, logs: dict | None = None, model_dir=MODEL_DIR) -> dict:
    """Copy a trained autoencoder and actors into the package, their weights stored as float16.

    actors: {policy name ('rl', 'rl-es', 'rl-les'): actor file}; logs: {policy: log.csv}.
    Half precision halves the files (the autoencoder's two 8192 x 256 layers
    dominate) and loads back into float32 networks; the shipped actors are
    re-tied to the shipped autoencoder's digest. Returns {name: bytes}.
    """
    import shutil

    import torch

    from .autoencoder import atomic_torch_save, load_torch_file

    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)

    def halved(state: dict) -> dict:
        return {k: v.half() if v.is_floating_point() else v for k, v in state.items()}

    payload = torch.load(autoencoder_path, map_location="cpu", weights_only=True)
    payload["state_dict"] = halved(payload["state_dict"])
    payload["extra"] = {**payload.get("extra", {}), "shipped_from": str(autoencoder_path), "stored_as": "float16"}
    payload["extra"].pop("history", None)
    ae_target = model_dir / "autoencoder.pt"
    atomic_torch_save(payload, ae_target)
    sizes = {"autoencoder.pt": ae_target.stat().st_size}
    digest = file_digest(ae_target)
    for policy, path in actors.items():
        actor_payload = torch.load(path, map_location="cpu", weights_only=True)
        load_torch_file(path, actor_payload["format"], "actor")  # same format checks as loading
        actor_payload["actor"] = halved(actor_payload["actor"])
        actor_payload["extra"] = {**actor_payload.get("extra", {}), "shipped_from": str(path),
                                  "autoencoder_path": None, "autoencoder_digest": digest, "stored_as": "float16"}
        target = model_dir / f"actor_{policy}.pt"
        atomic_torch_save(actor_payload, target)
        sizes[target.name] = target.stat().st_size
    for policy, log in (logs or {}).items():
        shutil.copyfile(log, model_dir / f"log_{policy}.csv")
    return sizes
