"""Training the learned parts: the autoencoder on a dataset, one DDPG agent, many agents on worker processes.

* ``train_autoencoder_on_dataset``: V images of the dataset's states, split by
  episode (held-out scenes), the cross-entropy autoencoder, per-class IoU on the
  held-out scenes, a latent scaler fitted on the training images only.
* ``train_agent``: one agent, choosing its checkpoint by the success rate on
  *validation* scenes (never the evaluation scenes; ``validation_callback``).
* ``train_many``: every (reward, seed) agent, ``workers`` processes at a time.
"""

from __future__ import annotations

import json
import math
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from .actor_input import ActorInput, actor_inputs_per_state, training_arrays
from .agents import POLICY_OF_SCHEME, LearnedPolicy, run_name
from .autoencoder import (
    AutoencoderConfig,
    LatentScaler,
    dead_units,
    encode,
    iou_per_class,
    save_autoencoder,
    split_train_val,
    train_autoencoder,
)
from .config import ReproductionConfig, SingulationConfig
from .dataset import load_dataset
from .ddpg import DDPGConfig, load_agent, save_actor, train_ddpg
from .env import SingulationEnv
from .files import atomic_write_text, check_writable, file_digest
from .processes import worker_pool
from .rewards import REWARD_SCHEMES
from .rollout import run_episode, scene_seeds
from .terminal import Ending

REPRODUCTION = ReproductionConfig()
"""The reproduction's defaults (validation scenes, seeds, workers)."""


def _state_episodes(dataset) -> np.ndarray:
    episodes = np.full(len(dataset.v), -1, np.int64)
    episodes[dataset.state] = dataset.episode
    episodes[dataset.next_state] = dataset.episode
    return episodes


def train_autoencoder_on_dataset(dataset_dir, out_path, max_images: int | None = None, ae_config=None,
                                 progress: bool = True) -> dict:
    """Train the autoencoder on up to ``max_images`` states of a dataset; save model + scaler to out_path.

    Images are taken by whole episodes (a seeded draw), then split by episode
    into training and held-out scenes. Returns a report: images, IoU per class
    on the held-out scenes, dead latent units, the history, seconds.
    """
    config = ae_config or AutoencoderConfig()
    max_images = config.images if max_images is None else max_images
    check_writable(out_path, "autoencoder")      # before the training, not after it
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


def validation_callback(actor_input: ActorInput, scenes: int = REPRODUCTION.validation_scenes,
                        seed: int = REPRODUCTION.evaluation_seed,
                        config: SingulationConfig | None = None):
    """``validate(agent, epoch)``: the agent's success rate on ``scenes`` validation scenes (one process)."""
    env = SingulationEnv(config or SingulationConfig())
    seeds = scene_seeds("validation", scenes, seed)

    def validate(agent, epoch) -> float:
        policy = LearnedPolicy(agent.actor, actor_input)
        wins = sum(run_episode(env, policy, s, record_heuristics=False)["terminal"] == Ending.SINGULATED for s in seeds)
        return wins / len(seeds)

    return validate


def train_agent(dataset_dir, autoencoder_path, scheme: str, out_dir, seed: int = 0, ddpg_overrides: dict | None = None,
                validation_scenes: int = REPRODUCTION.validation_scenes, progress: bool = True) -> dict:
    """Train one agent (reward ``scheme``) and write out_dir/{last,best}.pt, log.csv, config.json, actor.pt.

    Resumes from out_dir/last.pt. Returns a report with the best epoch and its validation success.
    """
    if scheme not in POLICY_OF_SCHEME:
        raise ValueError(f"reward must be one of {sorted(POLICY_OF_SCHEME)}, got {scheme!r}")
    out_dir = check_writable(out_dir, "agent's checkpoints", folder=True)    # before the training, not after it
    start = time.perf_counter()
    actor_input = ActorInput(autoencoder_path)
    dataset = load_dataset(dataset_dir)
    data = training_arrays(dataset, actor_input, scheme, cache_dir=dataset_dir)
    config = DDPGConfig(**{"actor_dim": data["actor_obs"].shape[1], "seed": seed, **(ddpg_overrides or {})})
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
    atomic_write_text(out_dir / "report.json", json.dumps(report, indent=1), digest=True)
    return report


def _train_job(job: dict) -> dict:
    torch.set_num_threads(1)  # one thread a process: two torch threads on two cores stall 10-40x
    return train_agent(progress=False, **job)


def epochs_logged(run_dir) -> int:
    """Epochs an agent's run folder has finished so far (rows of its log.csv; 0 before the first)."""
    try:
        return max(0, len((Path(run_dir) / "log.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


PROGRESS_POLL_S = 2.0
"""How often ``train_many`` looks at its agents' logs to move its bar (seconds)."""


def train_many(dataset_dir, autoencoder_path, out_dir, rewards=REWARD_SCHEMES, seeds=REPRODUCTION.seeds,
               workers: int = REPRODUCTION.workers, ddpg_overrides: dict | None = None,
               validation_scenes: int = REPRODUCTION.validation_scenes,
               progress: bool = True) -> list[dict]:
    """Train an agent for every (reward, seed), ``workers`` at a time; each resumes from its own checkpoint.

    Agents go to out_dir/<policy>_seed<seed>/. The encoded states are computed
    once here, before the workers start, so they all read the cache. The bar
    counts the epochs finished by all agents (read from their logs every
    ``PROGRESS_POLL_S``), so it moves every epoch, not only when an agent ends.
    Returns the reports in (reward, seed) order.
    """
    check_writable(out_dir, "agents", folder=True)
    actor_inputs_per_state(load_dataset(dataset_dir), ActorInput(autoencoder_path), cache_dir=dataset_dir)
    jobs = [{"dataset_dir": str(dataset_dir), "autoencoder_path": str(autoencoder_path), "scheme": r,
             "out_dir": str(Path(out_dir) / run_name(POLICY_OF_SCHEME[r], s)), "seed": s,
             "ddpg_overrides": ddpg_overrides, "validation_scenes": validation_scenes}
            for r in rewards for s in seeds]
    epochs = DDPGConfig(**{"actor_dim": 1, **(ddpg_overrides or {})}).epochs
    reports = {}
    bar = tqdm(total=len(jobs) * epochs, desc=f"{len(jobs)} agents", unit="epoch", disable=not progress)
    with worker_pool(workers) as pool:
        futures = {pool.submit(_train_job, job): i for i, job in enumerate(jobs)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=PROGRESS_POLL_S, return_when=FIRST_COMPLETED)
            for future in done:
                reports[futures[future]] = future.result()
            bar.n = sum(min(epochs, epochs_logged(job["out_dir"])) for job in jobs)
            bar.set_postfix(done=f"{len(reports)}/{len(jobs)} agents")
    bar.close()
    return [reports[i] for i in range(len(jobs))]
