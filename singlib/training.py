"""Training the learned parts: the autoencoder on a dataset, one DDPG agent, many agents on worker processes.

* ``train_autoencoder_on_dataset``: V images of the dataset's states, split by
  episode (held-out scenes), the cross-entropy autoencoder, per-class IoU on the
  held-out scenes, a latent scaler fitted on the training images only.
* ``train_agent``: one agent, choosing its checkpoint by the success rate on
  *validation* scenes (never the evaluation scenes; ``validation_callback``).
* ``train_many``: every (reward, seed) agent as batched ensembles (``singlib.ensemble``): ``plan_work`` plans
  the agents into jobs that keep ``workers`` cores busy to the end, each job trains as one stacked model in its
  own one-thread process (``backend="local"``) or as a Ray task on a cluster (``backend="ray"``). A job's agents
  are those ``train_agent`` would train, to float rounding, in the same folders and files.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import math
import os
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from tqdm.auto import tqdm

from .actor_input import (
    ActorInput,
    actor_inputs_per_state,
    heuristic_actions,
    heuristic_actions_per_state,
    training_arrays,
)
from .agents import AGENT_KINDS, POLICY_OF_SCHEME, LearnedPolicy, kind_overrides, policy_of, run_name
from .autoencoder import (
    AutoencoderConfig,
    LatentScaler,
    dead_units,
    encode,
    iou_per_class,
    resolve_threads,
    save_autoencoder,
    split_train_val,
    torch_threads,
    train_autoencoder,
)
from .config import BACKENDS, ENSEMBLE_THREADS, REPRODUCTION, SingulationConfig
from .dataset import load_dataset
from .compiled_step import check_compilable
from .ddpg import DDPGAgent, DDPGConfig
from .ddpg_training import CHECKPOINT_FORMAT, load_agent, read_saved_config, save_actor, train_ddpg
from .ensemble import train_ensemble
from .env import SingulationEnv
from .files import atomic_write_text, check_writable, file_digest, json_text, load_torch_file
from .observation import codes_from_visual_state
from .policies import Policy
from .processes import worker_pool
from .rewards import REWARD_SCHEMES
from .rollout import run_episode, scene_seeds
from .terminal import Ending


def _state_episodes(dataset) -> np.ndarray:
    episodes = np.full(len(dataset.v), -1, np.int64)
    episodes[dataset.state] = dataset.episode
    episodes[dataset.next_state] = dataset.episode
    return episodes


def train_autoencoder_on_dataset(dataset_dir, out_path, max_images: int | None = None, ae_config=None,
                                 progress: bool = True, threads: int | str | None = "all", device="cpu") -> dict:
    """Train the autoencoder on up to ``max_images`` states of a dataset; save model + scaler to out_path.

    Images are taken by whole episodes (a seeded draw), then split by episode
    into training and held-out scenes. Returns a report: images, IoU per class
    on the held-out scenes, dead latent units, the history, seconds. threads, device: as ``train_autoencoder``
    (default: every core, the CPU).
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
    # The stage trains alone: every core (restored after). The thread count changes the floats slightly.
    model, history = train_autoencoder(codes_train, codes_val, config, progress=progress, threads=threads,
                                       device=device)
    latents = encode(model, codes_train)
    scaler = LatentScaler.fit(latents)
    iou = iou_per_class(model, codes_val)
    dead = int(dead_units(latents).sum())
    report = {"dataset": str(dataset_dir), "images_train": len(codes_train), "images_val": len(codes_val),
              "iou_val": iou, "dead_units": dead, "latent_dim": config.latent_dim, "history": history,
              "threads": torch.get_num_threads() if threads is None else resolve_threads(threads),
              "seconds": time.perf_counter() - start}
    save_autoencoder(out_path, model, scaler, config, extra=report)
    return report


class Validator:
    """``validate(agent, epoch)``: the agent's success rate on ``scenes`` validation scenes (one process).

    Every agent and epoch is validated on the same scenes, so two things are kept (``cache``, the default):

    * the scenes themselves: the env remembers how each was built (``SingulationEnv.remember_scenes``) and a
      reset replays its physics instead of drawing, testing and settling it again -- the same bodies, bit for
      bit (a copied pymunk space would lose the solver's contact cache, and its episodes would differ);
    * the actor input of each scene's first state (the encoded latent, standardised, and the edge distances),
      computed once on first use: an episode starts with it instead of encoding its first image again. It is
      computed by the same call as ``LearnedPolicy.act`` (a batch of one), so every action is the one an
      uncached validation takes.

    So every score is the one an uncached validation gives (tests/test_learning.py). The actor's forward is not
    shared between agents: a batch of several rows computes it with other roundings.
    """

    def __init__(self, actor_input: ActorInput, scenes: int = REPRODUCTION.validation_scenes,
                 seed: int = REPRODUCTION.evaluation_seed, config: SingulationConfig | None = None,
                 cache: bool = True):
        self.env = SingulationEnv(config or SingulationConfig())
        if cache:
            self.env.remember_scenes()
        self.seeds = scene_seeds("validation", scenes, seed)
        self.actor_input, self.cache = actor_input, bool(cache)
        self._first_inputs: np.ndarray | None = None

    def first_inputs(self) -> np.ndarray:
        """(scenes, actor_dim) float32: the actor input of every validation scene's first state (computed once)."""
        if self._first_inputs is None:
            rows = []
            for scene_seed in self.seeds:
                _, info = self.env.reset(seed=scene_seed)
                codes = codes_from_visual_state(info["visual_state"])[None]
                rows.append(self.actor_input(codes, np.asarray(info["edge_distances"])[None])[0])
            self._first_inputs = np.stack(rows) if rows else np.zeros((0, 0), np.float32)
        return self._first_inputs

    def __call__(self, agent, epoch: int) -> float:
        policy = LearnedPolicy(agent.actor, self.actor_input)
        first = self.first_inputs() if self.cache else [None] * len(self.seeds)
        wins = sum(run_episode(self.env, _FirstInputGiven(policy, given), s, record_heuristics=False)["terminal"]
                   == Ending.SINGULATED for s, given in zip(self.seeds, first, strict=True))
        return wins / len(self.seeds)


class _FirstInputGiven(Policy):
    """A learned policy whose first action of an episode comes from a given actor input (None: computed)."""

    def __init__(self, policy: LearnedPolicy, first_input: np.ndarray | None):
        self.policy, self.first_input, self.name = policy, first_input, policy.name
        self.pushes = 0

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)
        self.pushes = 0

    def act(self, visual_state, info):
        self.pushes += 1
        if self.pushes == 1 and self.first_input is not None:
            return self.policy.actor.act(self.first_input)
        return self.policy.act(visual_state, info)


def validation_callback(actor_input: ActorInput, scenes: int = REPRODUCTION.validation_scenes,
                        seed: int = REPRODUCTION.evaluation_seed,
                        config: SingulationConfig | None = None) -> Validator:
    """``validate(agent, epoch)``: the agent's success rate on ``scenes`` validation scenes (a ``Validator``)."""
    return Validator(actor_input, scenes, seed, config)


def _check_scheme(scheme: str) -> None:
    if scheme not in POLICY_OF_SCHEME:
        raise ValueError(f"reward must be one of {sorted(POLICY_OF_SCHEME)}, got {scheme!r}")


def finish_agent(out_dir, scheme: str, seed: int, config: DDPGConfig, history: dict, *, transitions: int,
                 dataset_dir, autoencoder_path, validation_scenes: int, call_seconds: float) -> dict:
    """After training: out_dir/actor.pt (the best checkpoint's actor), actor_last.pt (the last epoch's) and
    report.json; returns the report. Used by the single and the batched trainer alike."""
    out_dir = Path(out_dir)
    best = load_agent(out_dir / "best.pt")
    scores = history["validation"]
    best_epoch = int(best.extra.get("epoch", len(scores)))
    report = {"reward": scheme, "policy": policy_of(scheme, config.method, config.imitation), "seed": seed,
              "method": config.method, "imitation": config.imitation, "imitation_weight": config.imitation_weight,
              "best_epoch": best_epoch,
              "best_validation": best.extra.get("validation", math.nan), "validation_scenes": validation_scenes,
              "last_validation": float(scores[-1]) if scores else math.nan,
              "epochs": config.epochs, "transitions": transitions, "dataset": str(Path(dataset_dir).resolve()),
              "autoencoder_path": str(Path(autoencoder_path).resolve()),
              "autoencoder_digest": file_digest(autoencoder_path),
              "folder": out_dir.name,
              # Training time over every (resumed) invocation, from the per-epoch log; this call's own time apart.
              "seconds": float(np.nansum(history["seconds"])), "call_seconds": call_seconds}
    save_actor(out_dir / "actor.pt", best, extra=actor_provenance(report))
    save_last_actor(out_dir, report)
    atomic_write_text(out_dir / "report.json", json_text(report, indent=1), digest=True)
    return report


def actor_provenance(report: dict) -> dict:
    """What an exported actor records of its agent's report: all but the call's own time (``call_seconds``), so an
    actor exported again by a resumed call keeps its bytes, and its digest (and every evaluation recorded with it)
    stays current."""
    return {key: value for key, value in report.items() if key != "call_seconds"}


def save_last_actor(out_dir, report: dict, regenerate: str | None = None) -> Path:
    """out_dir/actor_last.pt: the actor of out_dir/last.pt (the last epoch's weights) with the report's provenance,
    the checkpoint and its epoch; returns its path. ``regenerate`` says in an error how to make last.pt again."""
    out_dir = Path(out_dir)
    hint = {} if regenerate is None else {"regenerate": regenerate}
    checkpoint = load_torch_file(out_dir / "last.pt", CHECKPOINT_FORMAT, "DDPG checkpoint", **hint)
    last = DDPGAgent(*read_saved_config(checkpoint["config"]))
    last.load_state_dict(checkpoint["networks"])
    path = out_dir / "actor_last.pt"
    save_actor(path, last, extra={**actor_provenance(report), "checkpoint": "last", "epoch": checkpoint["epoch"]})
    return path


def train_agent(dataset_dir, autoencoder_path, scheme: str, out_dir, config: DDPGConfig = DDPGConfig(),
                validation_scenes: int = REPRODUCTION.validation_scenes, progress: bool = True,
                device="cpu", compile_step: bool = False) -> dict:
    """Train one agent (reward ``scheme``, seed ``config.seed``) and write out_dir/{last,best}.pt, log.csv,
    config.json, actor.pt, actor_last.pt, report.json.

    Resumes from out_dir/last.pt. Returns a report with the best epoch and its validation success. A config with
    ``method`` / ``imitation`` / ``imitation_weight`` trains an agent beyond the paper (behaviour cloning, DDPG+BC;
    ``singlib.agents.AGENT_KINDS``). The networks' widths are the data's (``singlib.ddpg_training.data_sizes``).
    compile_step: the step compiled (``singlib.compiled_step``, ``--compile``).
    """
    _check_scheme(scheme)
    out_dir = check_writable(out_dir, "agent's checkpoints", folder=True)    # before the training, not after it
    if compile_step:
        check_compilable(device)
    start = time.perf_counter()
    actor_input = ActorInput(autoencoder_path)
    dataset = load_dataset(dataset_dir)
    data = training_arrays(dataset, actor_input, scheme, cache_dir=dataset_dir, imitation=config.imitation,
                           progress=progress)
    validate = validation_callback(actor_input, validation_scenes) if validation_scenes else None
    _, history = train_ddpg(data, config, validate=validate, checkpoint_dir=Path(out_dir), progress=progress,
                            device=device, compile_step=compile_step)
    return finish_agent(out_dir, scheme, config.seed, config, history, transitions=len(dataset),
                        dataset_dir=dataset_dir,
                        autoencoder_path=autoencoder_path, validation_scenes=validation_scenes,
                        call_seconds=time.perf_counter() - start)


class Member(NamedTuple):
    """One agent of ``train_slice`` / ``train_many``: a trained policy (``singlib.agents.AGENT_KINDS``), its seed and,
    for DDPG+BC, lambda (None: the base config's). Its folder is ``folder_name``."""

    policy: str
    seed: int
    imitation_weight: float | None = None

    @classmethod
    def of(cls, entry) -> Member:
        """A Member from a (policy or reward scheme, seed[, imitation_weight]) tuple: ('les', 1) is RL-LES seed 1."""
        name, seed, *weight = entry
        policy = POLICY_OF_SCHEME.get(name, name)
        if policy not in AGENT_KINDS:
            raise ValueError(f"{name!r} is neither a reward scheme {sorted(POLICY_OF_SCHEME)} nor a trained policy "
                             f"{list(AGENT_KINDS)}")
        return cls(policy, int(seed), float(weight[0]) if weight and weight[0] is not None else None)

    @property
    def reward(self) -> str:
        return AGENT_KINDS[self.policy].reward

    def config(self, base: DDPGConfig = DDPGConfig()) -> DDPGConfig:
        """The member's DDPGConfig: ``base`` (the schedule and networks every member shares) with the member's
        seed, its kind's method and imitation, then its lambda."""
        changes = {"seed": self.seed, **kind_overrides(self.policy)}
        if changes["imitation"] == "none":
            changes["imitation_weight"] = 0.0
        elif self.imitation_weight is not None:
            changes["imitation_weight"] = self.imitation_weight
        return dataclasses.replace(base, **changes)

    def folder_name(self) -> str:
        """``run_name(policy, seed)``, with ``_lambda<weight>`` for a member whose lambda is its own."""
        base = run_name(self.policy, self.seed)
        return base if self.imitation_weight is None else f"{base}_lambda{self.imitation_weight:g}"


def train_slice(dataset_dir, autoencoder_path, out_dir, members, ddpg: DDPGConfig = DDPGConfig(),
                validation_scenes: int = REPRODUCTION.validation_scenes, progress: bool = True, device="cpu",
                threads: int | None = 1, until: int | None = None, compile_step: bool = False) -> list[dict]:
    """Train a slice of agents as one batched ensemble; members: [(reward scheme or trained policy, seed[, lambda])]
    (``Member.of``), all of one method (DDPG or behaviour cloning). ddpg: the config every member shares (its seed,
    method and imitation are each member's: ``Member.config``).

    Each agent goes to out_dir/<policy>_seed<seed>/ (``Member.folder_name``) with the files of ``train_agent`` and
    resumes from them.
    threads: torch threads for this call (restored after; None leaves them). until: stop every member after this
    epoch (default: the schedule's last; a later call continues from there). compile_step: the step compiled
    (``singlib.compiled_step``, ``--compile``). Returns the reports of the members
    that reached the schedule's last epoch (actor.pt, actor_last.pt and report.json are written for those only),
    in member order.
    """
    members = [Member.of(m) for m in members]
    configs = [m.config(ddpg) for m in members]                    # a bad combination fails here, before the work
    start = time.perf_counter()
    with torch_threads(threads):
        actor_input = ActorInput(autoencoder_path)
        dataset = load_dataset(dataset_dir)
        data = training_arrays(dataset, actor_input, members[0].reward, cache_dir=dataset_dir)  # shared but reward
        rewards = {scheme: dataset.rewards(scheme) for scheme in dict.fromkeys(m.reward for m in members)}
        imitated = {c.imitation for c in configs} - {"none"}
        heuristic = {h: heuristic_actions(dataset, h, cache_dir=dataset_dir) for h in sorted(imitated)}
        folders = [Path(out_dir) / m.folder_name() for m in members]
        # one validator for the slice: its scenes' first actor inputs are encoded once for every member and epoch
        validate = validation_callback(actor_input, validation_scenes) if validation_scenes else None
        epochs = configs[0].epochs
        stop = epochs if until is None else min(int(until), epochs)
        results = train_ensemble(data, configs, rewards=[rewards[m.reward] for m in members],
                                 validates=[validate] * len(members), checkpoint_dirs=folders, progress=progress,
                                 device=device, until=[stop] * len(members), compile_step=compile_step,
                                 heuristic_actions=[heuristic[c.imitation] for c in configs] if imitated else None)
    seconds = time.perf_counter() - start
    if stop < epochs:
        return []
    return [finish_agent(folder, m.reward, m.seed, config, history, transitions=len(dataset), dataset_dir=dataset_dir,
                         autoencoder_path=autoencoder_path, validation_scenes=validation_scenes,
                         call_seconds=seconds)
            for m, config, folder, (_, history) in zip(members, configs, folders, results, strict=True)]


def plan_slices(members, slices: int) -> list[list]:
    """Cut the members into ``slices`` consecutive slices of near-equal size (9 into 2: 5 and 4), in order."""
    members = list(members)
    slices = max(1, min(int(slices), len(members)))
    size, extra = divmod(len(members), slices)
    out, first = [], 0
    for i in range(slices):
        count = size + (i < extra)
        out.append(members[first:first + count])
        first += count
    return out


class Job(NamedTuple):
    """One ensemble of a ``plan_work`` plan: ``members`` train together from where their folders are up to epoch
    ``until``, once the job ``after`` (an index into the plan, or None) has finished. A ``background`` job runs
    at the lowest CPU priority: it takes what the others leave of the cores."""

    members: list
    until: int
    after: int | None = None
    background: bool = False


def plan_work(members, cores: int, epochs: int) -> list[Job]:
    """Jobs that keep ``cores`` one-thread processes busy to the end, for ``epochs`` epochs of every member.

    With M members on W cores, M = q W + r: when r = 0 (or epochs < 2), W slices of q members (``plan_slices``).
    Otherwise one extra member rides along with each of the first r slices (q + 1 members) up to epoch
    h = round(r epochs / W); from there that slice goes on with its q members to the end, and the extra member
    goes on alone, as a background job, in the time the cores have left. Every core then does about
    M epochs / W agent-epochs (McNaughton's wrap-around rule for splitting work over machines). 9 agents on 2
    cores, 50 epochs: [5 members to epoch 25], [4 members to 50], then [4 to 50] and, in the background,
    [1 to 50] -- 225 agent-epochs a core instead of 250 and 200.

    The plan depends only on (members, cores, epochs). A member's weights depend on the groups it trained in
    (``singlib.ensemble``), and each job's group and epochs are fixed here, so the same plan gives the same bits
    however the jobs' times fall (on one device, torch version and thread count).
    """
    members = list(members)
    cores = max(1, min(int(cores), len(members)))
    q, r = divmod(len(members), cores)
    if r == 0 or epochs < 2:
        return [Job(part, epochs) for part in plan_slices(members, cores)]
    base, extra = members[:q * cores], members[q * cores:]
    h = min(epochs - 1, max(1, round(r * epochs / cores)))
    jobs = []
    for i in range(cores):
        part = base[i * q:(i + 1) * q]
        if i < r:
            jobs.append(Job([*part, extra[i]], h))
            first = len(jobs) - 1
            if part:
                jobs.append(Job(part, epochs, after=first))
            jobs.append(Job([extra[i]], epochs, after=first, background=True))
        else:
            jobs.append(Job(part, epochs))
    return jobs


def _slice_job(job: dict) -> list[dict]:
    # one thread a process (set inside train_slice): two torch threads on two cores stall 10-40x
    if job.pop("background", False) and hasattr(os, "nice"):
        os.nice(19)        # the lowest priority: this process only takes what the others leave (not undone after)
    return train_slice(progress=False, **job)


def _run_local(jobs: list[dict], folders: list[Path], epochs: int, progress: bool) -> list[list[dict]]:
    """Every job in a worker process (``singlib.processes.worker_pool``) as soon as the job it waits for is done;
    the bar counts the epochs the agents in ``folders`` have logged."""
    reports = {}

    def logged() -> int:
        return sum(min(epochs, epochs_logged(folder)) for folder in folders)

    # initial: epochs a resumed run already has, so the rate and the time left count only this call's epochs
    bar = tqdm(total=len(folders) * epochs, initial=logged(), desc=f"{len(folders)} agents", unit="epoch",
               disable=not progress)
    # Background jobs get a pool of their own: a worker that lowered its priority never runs a normal job after.
    normal, background = _most_at_once(jobs), sum(1 for job in jobs if job["background"])
    with contextlib.ExitStack() as stack:
        pools = {False: stack.enter_context(worker_pool(normal)),
                 True: stack.enter_context(worker_pool(background)) if background else None}
        futures = {}

        def submit_ready():
            for i, job in enumerate(jobs):
                if i not in reports and i not in futures.values() and (job["after"] is None or job["after"] in reports):
                    futures[pools[job["background"]].submit(_slice_job, _job_arguments(job))] = i

        submit_ready()
        while futures:
            done, _ = wait(set(futures), timeout=PROGRESS_POLL_S, return_when=FIRST_COMPLETED)
            for future in done:
                reports[futures.pop(future)] = future.result()
            submit_ready()
            bar.n = logged()
            bar.set_postfix(done=f"{sum(len(r) for r in reports.values())}/{len(folders)} agents")
            bar.refresh()
    bar.close()
    return [reports[i] for i in range(len(jobs))]


def _job_arguments(job: dict) -> dict:
    """A planned job as train_slice's keyword arguments (and ``background``)."""
    return {k: v for k, v in job.items() if k != "after"}


def _most_at_once(jobs: list[dict]) -> int:
    """The most normal (not background) jobs of a plan that can run at once: those with no predecessor, plus, per
    job, its normal followers less one (the follower that takes over its process)."""
    followers = [sum(1 for job in jobs if job["after"] == i and not job["background"]) for i in range(len(jobs))]
    starts = sum(1 for job in jobs if job["after"] is None and not job["background"])
    return max(1, starts + sum(max(0, f - 1) for f in followers))


def _run_ray(jobs: list[dict], address: str | None, progress: bool) -> list[list[dict]]:
    """Every job as a Ray task of ``threads`` CPUs (a background job reserves none), started once the job it waits
    for is done (the same plan and thread count give the same weights as the local backend). The paths in the
    jobs must be readable and writable by every node: a shared folder."""
    # Ray is an optional extra (pip install "singlib[cluster]"), large and slow to import: imported only here.
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(_slice_job)
        reports, pending = {}, {}

        def submit_ready():
            for i, job in enumerate(jobs):
                if i not in reports and i not in pending.values() and (job["after"] is None or job["after"] in reports):
                    cpus = 0 if job["background"] else (job["threads"] or 1)
                    # no lowered priority on Ray (its workers run later tasks): a background job reserves no CPU
                    arguments = {**_job_arguments(job), "background": False}
                    pending[task.options(num_cpus=cpus).remote(arguments)] = i

        with tqdm(total=len(jobs), desc="jobs (ray)", disable=not progress) as bar:
            submit_ready()
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                reports[pending.pop(done[0])] = ray.get(done[0])
                submit_ready()
                bar.update(1)
        return [reports[i] for i in range(len(jobs))]
    finally:
        if started_here:
            ray.shutdown()


def epochs_logged(run_dir) -> int:
    """Epochs an agent's run folder has finished so far (rows of its log.csv; 0 before the first)."""
    try:
        return max(0, len((Path(run_dir) / "log.csv").read_text(encoding="utf-8").splitlines()) - 1)
    except OSError:
        return 0


PROGRESS_POLL_S = 2.0
"""How often ``train_many`` looks at its agents' logs to move its bar (seconds)."""


def train_many(dataset_dir, autoencoder_path, out_dir, rewards=REWARD_SCHEMES, seeds=REPRODUCTION.seeds,
               workers: int = REPRODUCTION.workers, ddpg: DDPGConfig = DDPGConfig(),
               validation_scenes: int = REPRODUCTION.validation_scenes,
               progress: bool = True, backend: str = BACKENDS[0], address: str | None = None, device="cpu",
               threads: int = ENSEMBLE_THREADS, members=None, compile_step: bool = False) -> list[dict]:
    """Train an agent for every (reward, seed) as batched ensembles on ``workers`` cores; each agent resumes from
    its folder.

    Agents go to out_dir/<policy>_seed<seed>/ (the files of ``train_agent``). The (reward, seed) list, in
    reward-major order, is planned by ``plan_work`` into jobs that keep ``workers`` cores busy to the end (9 agents
    on 2: 5 agents to epoch 25 and 4 to the end, then 4 to the end and 1 in the background); each job trains as
    one ``singlib.ensemble`` model with ``threads`` torch threads, in a local process (``backend='local'``) or as
    a Ray task (``backend='ray'``, on the cluster at ``address``, or a local Ray instance if None), once the job
    it follows is done. The same plan and threads give the same weights, bit for bit, on either backend and
    however the jobs' times fall.
    The encoded states are computed once here, before the slices start, so they all read the cache. Locally the
    bar counts the epochs finished by all agents (read from their logs every ``PROGRESS_POLL_S``).
    ddpg: the config every agent shares (its seed, method and imitation are each agent's: ``Member.config``).
    members: instead of rewards x seeds, any list of agents, (policy or reward scheme, seed[, lambda]) each
    (``Member.of``), e.g. [('bc-es', 0), ('rl-bc-les', 0, 1.0)]: the agents beyond the paper. Members of different
    methods (DDPG, behaviour cloning) cannot stack: each method's members are planned and run in turn, in order of
    first appearance. compile_step: every job's step compiled (``singlib.compiled_step``, ``--compile``; each
    process compiles it once).
    Returns the reports in (reward, seed) order (``members``' order).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ValueError("the ray backend needs Ray, which is not installed: pip install 'singlib[cluster]'")
    check_writable(out_dir, "agents", folder=True)
    if compile_step:
        check_compilable(device)                              # here, not in each job after the data is read
    members = [Member.of(m) for m in (members if members is not None else [(r, s) for r in rewards for s in seeds])]
    configs = [m.config(ddpg) for m in members]                     # a bad combination fails here, before the work
    if len(set(members)) != len(members):
        raise ValueError("an agent is listed twice (one folder would be trained twice at once)")
    dataset = load_dataset(dataset_dir)
    actor_inputs_per_state(dataset, ActorInput(autoencoder_path), cache_dir=dataset_dir)
    if any(c.imitation != "none" for c in configs):          # computed once here, before the slices read it
        heuristic_actions_per_state(dataset, cache_dir=dataset_dir, progress=progress)
    epochs = configs[0].epochs
    common = {"dataset_dir": str(dataset_dir), "autoencoder_path": str(autoencoder_path), "out_dir": str(out_dir),
              "ddpg": ddpg, "validation_scenes": validation_scenes, "device": str(device),
              "threads": threads, "compile_step": bool(compile_step)}
    done = []
    for method in dict.fromkeys(c.method for c in configs):
        group = [tuple(m) for m, c in zip(members, configs, strict=True) if c.method == method]
        jobs = [{**common, "members": job.members, "until": job.until, "after": job.after,
                 "background": job.background} for job in plan_work(group, workers, epochs)]
        if backend == "local":
            folders = [Path(out_dir) / Member.of(m).folder_name() for m in group]
            done += _run_local(jobs, folders, epochs, progress)
        else:
            done += _run_ray(jobs, address, progress)
    by_folder = {Path(report["folder"]).name: report for part in done for report in part}
    return [by_folder[m.folder_name()] for m in members]
