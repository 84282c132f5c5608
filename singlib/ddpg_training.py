"""Training a DDPG agent: the one epoch loop of both trainers, its checkpoints, resume and log, the agent files.

The algorithm -- networks, losses and one step -- is ``singlib.ddpg``; this module is what runs it over a dataset
for many epochs and keeps the result on disk. Read top to bottom: the data checks, the run's history and
checkpoints (last.pt, written in two steps so that the members of a group commit an epoch together), the one epoch
loop (``train_epochs``; ``train_ddpg`` for one agent), the agent and actor files, the training log.
``singlib.ensemble`` trains K agents with the same loop.
"""

from __future__ import annotations

import csv
import hashlib
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from tqdm.auto import tqdm

from .config import DEFAULT_SIZES, DDPGConfig, NetworkSizes
from .ddpg import (DATA_KEYS, IMITATION_KEY, STAT_NAMES, Actor, Batch, DDPGAgent, critic_view, ddpg_step,
                   make_optimizers, to_tensors, unused_stats)
from .compiled_step import CompiledStep
from .device import flushed_denormals, resolve_device, to_cpu
from .files import (atomic_torch_save, atomic_write_csv, atomic_write_json, digest_path, load_torch_file, plain,
                    recorded_digest, replace_pair, sha256_file, verify_digest, write_digest)

REGENERATE_CHECKPOINT = "delete it to train this agent from scratch"
REGENERATE_AGENT = "train the agent again into a new folder (`singlib train --out NEW ...`)"
REGENERATE_ACTOR = ("train it again (`singlib train`); a shipped actor: reinstall singlib or `singlib ship` "
                    "a full run")
CHECKPOINT_FORMAT = "singlib.ddpg-checkpoint/1"
"""Format of last.pt: everything needed to resume training (networks, optimisers, history)."""
AGENT_FORMAT = "singlib.ddpg-agent/1"
"""Format of best.pt / save_agent: actor, critic and their targets, no optimiser state."""
ACTOR_FORMAT = "singlib.actor/1"
"""Format of save_actor: the actor alone (what is shipped)."""

LOG_COLUMNS = ("epoch", "critic_loss", "actor_loss", "mean_q", "validation", "seconds", "penalty",
               "preactivation", "imitation")
"""Columns of log.csv and keys of the history dict, one entry per epoch (a column the run has no use for is NaN:
the critic's of behaviour cloning, the imitation loss of plain DDPG)."""

# ------------------------------------------------------------------------------------------------
# Data
# ------------------------------------------------------------------------------------------------

SIZE_KEYS = ("actor_obs", "full_state", "action")
"""The arrays whose widths are the networks' sizes, in ``NetworkSizes`` order."""


def data_sizes(data: dict) -> NetworkSizes:
    """The networks' widths a training dataset sets: its actor_obs, full_state and action columns (each (N, width))."""
    for key in SIZE_KEYS:
        if np.ndim(data[key]) != 2:
            raise ValueError(f"data[{key!r}] must be 2-D (N, width), got shape {np.shape(data[key])}")
    return NetworkSizes(*(int(np.shape(data[key])[1]) for key in SIZE_KEYS))


def check_data(data: dict, config: DDPGConfig) -> int:
    """Validate a dataset dict of numpy arrays for training with this config; returns the number of rows N.

    actor_obs, next_actor_obs (N, actor_dim); full_state, next_full_state (N, full_state_dim);
    action (N, action_dim) in [-1, 1]; reward (N,); done (N,) bool (or 0/1). All finite. The widths are the
    data's own (``data_sizes``): the next state's must be the state's.
    """
    missing = [k for k in DATA_KEYS if k not in data]
    if missing:
        raise ValueError(f"training data is missing arrays {missing}; it needs {list(DATA_KEYS)}")
    n = len(data["reward"])
    sizes = data_sizes(data)
    widths = {"actor_obs": sizes.actor_dim, "next_actor_obs": sizes.actor_dim,
              "full_state": sizes.full_state_dim, "next_full_state": sizes.full_state_dim,
              "action": sizes.action_dim}
    for key in DATA_KEYS:
        a = np.asarray(data[key])
        want = (n, widths[key]) if key in widths else (n,)
        if a.shape != want:
            raise ValueError(f"data[{key!r}] must have shape {want}, got {a.shape}")
        if key == "done":
            if not (a.dtype == bool or np.isin(a, (0, 1)).all()):
                raise ValueError("data['done'] must be bool (True only for real terminals)")
        elif not np.isfinite(a).all():
            raise ValueError(f"data[{key!r}] holds NaN or infinite values")
    if n and np.abs(np.asarray(data["action"])).max() > 1 + 1e-6:
        raise ValueError("data['action'] must lie in [-1, 1]")
    if n == 0:
        raise ValueError("training data is empty")
    if config.imitation != "none":
        if IMITATION_KEY not in data:
            raise ValueError(f"imitation {config.imitation!r} needs data[{IMITATION_KEY!r}], the heuristic's action "
                             "(N, 2) on every state (``singlib.actor_input.training_arrays(..., imitation=...)``)")
        a = np.asarray(data[IMITATION_KEY])
        if a.shape != (n, sizes.action_dim):
            raise ValueError(f"data[{IMITATION_KEY!r}] must have shape {(n, sizes.action_dim)}, got {a.shape}")
        if not np.isfinite(a).all() or np.abs(a).max() > 1 + 1e-6:
            raise ValueError(f"data[{IMITATION_KEY!r}] must be finite and lie in [-1, 1]")
    return n


def data_fingerprint(data: dict) -> str:
    """A hash of the dataset's arrays (shape, dtype, bytes), the heuristic's actions too where the data hold them:
    resuming on other data is refused."""
    h = hashlib.blake2b(digest_size=16)
    for key in (*DATA_KEYS, *((IMITATION_KEY,) if IMITATION_KEY in data else ())):
        a = np.ascontiguousarray(data[key])
        h.update(f"{key}{a.shape}{a.dtype}".encode())
        h.update(memoryview(a).cast("B"))
    return h.hexdigest()


# ------------------------------------------------------------------------------------------------
# Training: checkpoints, and the one epoch loop of both trainers
# ------------------------------------------------------------------------------------------------

def empty_history() -> dict:
    """{column: []} for every LOG_COLUMNS entry: the history of an agent before its first epoch."""
    return {k: [] for k in LOG_COLUMNS}


def with_every_log_column(history: dict) -> dict:
    """``history`` (a checkpoint's) completed in place with every LOG_COLUMNS key: a column added after the
    checkpoint was written is NaN for each of its epochs."""
    for key in LOG_COLUMNS:
        history.setdefault(key, [math.nan] * len(history["epoch"]))
    return history


def saved_config(config: DDPGConfig, sizes: NetworkSizes) -> dict:
    """The "config" of every agent file and checkpoint: the sizes, then the config's fields (plain values). Files
    written before the sizes left DDPGConfig hold the same keys in the same order."""
    return {**NetworkSizes(*sizes)._asdict(), **config.to_dict()}


def read_saved_config(saved: dict) -> tuple[DDPGConfig, NetworkSizes]:
    """Inverse of ``saved_config``: (config, sizes). A field added to the config later takes its default."""
    sizes = NetworkSizes(*(saved.get(name, default) for name, default in DEFAULT_SIZES._asdict().items()))
    return DDPGConfig.from_dict({k: v for k, v in saved.items() if k not in NetworkSizes._fields}), sizes


def _comparable(saved: dict) -> dict:
    # epochs may grow on resume ("train 10 more"); everything else must match. Fields added to the config
    # later take their defaults in a checkpoint that predates them.
    full = saved_config(*read_saved_config(saved))
    return {k: v for k, v in full.items() if k != "epochs"}


def epoch_order(config: DDPGConfig, n: int, epoch: int) -> np.ndarray:
    """The order of the n transitions in this epoch (1-based): a permutation drawn from
    numpy.random.default_rng([seed, epoch]), or 0..n-1 with shuffle=False."""
    if not config.shuffle:
        return np.arange(n)
    return np.random.default_rng([config.seed, epoch]).permutation(n)


class Checkpoint(NamedTuple):
    """What last.pt holds, checked against the run's config and data (``read_checkpoint``)."""

    networks: dict
    """{'actor', 'critic', 'actor_target', 'critic_target'}: state dicts of the single-agent networks."""
    actor_optimizer: dict
    critic_optimizer: dict
    history: dict
    epoch: int
    best_score: float
    best_epoch: int


def read_checkpoint(last: Path, config: DDPGConfig, sizes: NetworkSizes, fingerprint: str) -> Checkpoint:
    """Read last.pt for resuming a run of this config on this data (its sizes and fingerprint); one-line ValueError
    naming the file if it was trained with another config (``epochs`` may differ), on other data, or is
    inconsistent."""
    ck = load_torch_file(last, CHECKPOINT_FORMAT, "DDPG checkpoint", REGENERATE_CHECKPOINT)
    try:
        saved, wanted = ck["config"], _comparable(saved_config(config, sizes))
        if _comparable(saved) != wanted:
            diff = sorted(k for k, v in wanted.items() if saved.get(k) != v)
            raise ValueError(f"cannot resume, the checkpoint was trained with another config (fields {diff} "
                             f"differ); use another checkpoint_dir or the same config")
        if ck["data_fingerprint"] != fingerprint:
            raise ValueError("cannot resume, the checkpoint was trained on other data")
        if ck["epoch"] > config.epochs:
            raise ValueError(f"holds {ck['epoch']} epochs, more than config.epochs={config.epochs}")
        return Checkpoint(ck["networks"], ck["actor_optimizer"], ck["critic_optimizer"], ck["history"],
                          int(ck["epoch"]), ck["best_score"], ck["best_epoch"])
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        message = str(error) if isinstance(error, ValueError) else f"checkpoint is inconsistent: {error!r}"
        raise ValueError(f"{last}: {message}") from None


def checkpoint_epochs(folder) -> int:
    """Epochs the run in ``folder`` has finished, from its last.pt (0 without a folder or a last.pt)."""
    if folder is None or not (Path(folder) / "last.pt").exists():
        return 0
    return int(load_torch_file(Path(folder) / "last.pt", CHECKPOINT_FORMAT, "DDPG checkpoint",
                               REGENERATE_CHECKPOINT).get("epoch", 0))


def write_run_config(folder: Path, config: DDPGConfig, sizes: NetworkSizes, rows: int, fingerprint: str) -> None:
    """folder/config.json: the config (seed included) with the data's sizes, the number of rows and the data
    fingerprint."""
    atomic_write_json(folder / "config.json", {
        "format": CHECKPOINT_FORMAT, "config": saved_config(config, sizes), "seed": config.seed,
        "data_rows": rows, "data_fingerprint": fingerprint, "torch_version": str(torch.__version__)}, digest=True)


PENDING_CHECKPOINT = "last.pt.new"
"""An epoch's last.pt while the other members of its group still write theirs (``write_epoch_checkpoint``)."""


def write_epoch_checkpoint(folder: Path, agent: DDPGAgent, actor_optimizer: dict, critic_optimizer: dict,
                           history: dict, epoch: int, best_score: float, best_epoch: int, fingerprint: str,
                           improved: bool) -> None:
    """After an epoch, the first of its two steps: best.pt (if ``improved``) and the epoch's checkpoint as
    ``PENDING_CHECKPOINT``, each written atomically; ``commit_epoch`` makes it last.pt once every member of the
    group has written its own.

    actor_optimizer, critic_optimizer: the optimisers' state dicts (``torch.optim.Adam.state_dict()`` of the
    agent's own parameters). A member's weights depend on the group it trains in, so a group's members must
    resume from one epoch: a run stopped between two members' files must not leave one at epoch e and another at
    e - 1 (the one behind would redo epoch e alone, and come out slightly different). best.pt goes first: if we
    crash before the commit, the resumed run redoes this epoch (deterministically) and rewrites it.
    """
    if improved:
        save_agent(folder / "best.pt", agent, {"epoch": epoch, "validation": history["validation"][-1]})
    atomic_torch_save({
        "format": CHECKPOINT_FORMAT, "config": saved_config(agent.config, agent.sizes), "epoch": epoch,
        "networks": agent.state_dict(), "actor_optimizer": to_cpu(actor_optimizer),
        "critic_optimizer": to_cpu(critic_optimizer), "history": history,
        "best_score": best_score, "best_epoch": best_epoch, "data_fingerprint": fingerprint,
    }, folder / PENDING_CHECKPOINT)


def commit_epoch(folder: Path, history: dict) -> None:
    """The second step, once every member of the group has its pending checkpoint: it becomes last.pt, then
    log.csv is written (atomically) from ``history``."""
    replace_pair(folder / PENDING_CHECKPOINT, folder / "last.pt")
    write_log(folder, history)


def write_log(folder: Path, history: dict) -> None:
    """folder/log.csv: one row per epoch of ``history``, columns LOG_COLUMNS, with its digest."""
    atomic_write_csv(folder / "log.csv", LOG_COLUMNS, zip(*(history[k] for k in LOG_COLUMNS), strict=True),
                     digest=True)


def settle_checkpoints(folders) -> None:
    """Before a group resumes: finish or undo the commit of an epoch that a stopped run left half done.

    Pending checkpoints of epoch e are made last.pt where every member still at e - 1 has its pending file and
    the commit had begun (some member already has epoch e in last.pt: the group's pending files were all written
    before the first commit) or every member of the group is pending. Any other pending file is deleted (its
    epoch is redone). A sidecar left waiting by a kill inside ``replace_pair`` becomes last.pt's if it is last.pt's
    digest. Then a log.csv with fewer or more rows than last.pt's epochs is written again from last.pt's history.
    The trainers call this once before a group resumes (``train_ddpg``, ``singlib.ensemble.train_ensemble``)."""
    folders = [Path(f) for f in folders if f is not None]
    for folder in folders:
        waiting = digest_path(folder / PENDING_CHECKPOINT)
        if waiting.exists() and not (folder / PENDING_CHECKPOINT).exists():
            digest = recorded_digest(folder / PENDING_CHECKPOINT)
            if (folder / "last.pt").exists() and digest == sha256_file(folder / "last.pt"):
                write_digest(folder / "last.pt", digest)
            waiting.unlink()
    committed = {folder: checkpoint_epochs(folder) for folder in folders}
    pending = {folder: _pending_epoch(folder) for folder in folders}
    for epoch in sorted({e for e in pending.values() if e is not None}):
        behind = [f for f in folders if committed[f] == epoch - 1]
        ready = [f for f in behind if pending[f] == epoch]
        begun = any(committed[f] == epoch for f in folders) or len(ready) == len(folders)
        if ready and begun and len(ready) == len(behind):
            for folder in ready:
                replace_pair(folder / PENDING_CHECKPOINT, folder / "last.pt")
                committed[folder], pending[folder] = epoch, None
    for folder in folders:
        if pending[folder] is not None:
            for path in (folder / PENDING_CHECKPOINT, digest_path(folder / PENDING_CHECKPOINT)):
                path.unlink(missing_ok=True)
        if committed[folder] and _log_rows(folder) != committed[folder]:
            history = load_torch_file(folder / "last.pt", CHECKPOINT_FORMAT, "DDPG checkpoint",
                                      REGENERATE_CHECKPOINT)["history"]
            write_log(folder, with_every_log_column(history))


def _pending_epoch(folder: Path) -> int | None:
    """The epoch of folder's pending checkpoint, None without one, -1 for one that does not read back."""
    if not (folder / PENDING_CHECKPOINT).exists():
        return None
    try:
        return int(load_torch_file(folder / PENDING_CHECKPOINT, CHECKPOINT_FORMAT, "DDPG checkpoint")["epoch"])
    except (ValueError, KeyError, TypeError):
        return -1


def _log_rows(folder: Path) -> int:
    """Rows (epochs) of folder/log.csv, 0 without one."""
    try:
        with open(folder / "log.csv", encoding="utf-8", newline="") as f:
            return max(0, sum(1 for _ in csv.reader(f)) - 1)
    except FileNotFoundError:
        return 0


class DivergedError(ValueError):
    """Training produced a non-finite loss or statistic; the agent's files keep the epoch before."""


class AgentLearner:
    """One agent as ``train_epochs`` trains it (a learner of K = 1 member): the agent, its two Adam optimisers and
    the training tensors on the device. ``singlib.ensemble.EnsembleLearner`` is the same interface for K agents.
    compile_step: each step through ``singlib.compiled_step.CompiledStep`` (the same arithmetic, compiled).
    """

    members = 1

    def __init__(self, config: DDPGConfig, train_data: dict, device="cpu", compile_step: bool = False):
        self.config, self.device, self.sizes = config, resolve_device(device), data_sizes(train_data)
        self.agent = DDPGAgent(config, self.sizes).to(self.device)
        self.actor_opt, self.critic_opt = make_optimizers(self.agent)
        self.data = to_tensors(critic_view(train_data, config), self.device)
        self.compiled = (CompiledStep(self.agent, self.actor_opt, self.critic_opt, config, stacked=False)
                         if compile_step else None)

    def step(self, idx: torch.Tensor) -> torch.Tensor:
        """One ``ddpg_step`` on the rows idx (1, B) -> statistics (1, 6), columns STAT_NAMES."""
        batch = Batch(*(None if t is None else t.index_select(0, idx[0]) for t in self.data))
        if self.compiled is not None:
            return self.compiled(batch)[None]
        return ddpg_step(self.agent, self.actor_opt, self.critic_opt, batch, self.config)[None]

    def member(self, k: int) -> DDPGAgent:
        """The agent (k = 0), on the training device."""
        return self.agent

    def optimizer_states(self, k: int) -> tuple[dict, dict]:
        return self.actor_opt.state_dict(), self.critic_opt.state_dict()

    def load_member(self, k: int, checkpoint: Checkpoint) -> None:
        self.agent.load_state_dict(checkpoint.networks)
        self.actor_opt.load_state_dict(checkpoint.actor_optimizer)
        self.critic_opt.load_state_dict(checkpoint.critic_optimizer)


def _check_finite(means: list[list[float]], epoch: int, configs, folders) -> None:
    """DivergedError naming the epoch and the agent if any member's epoch statistics are NaN or infinite."""
    for k, row in enumerate(means):
        unused = unused_stats(configs[k])
        bad = [(name, value) for name, value in zip(STAT_NAMES, row, strict=True)
               if name not in unused and not math.isfinite(value)]
        if bad:
            name, value = bad[0]
            where = str(folders[k]) if folders[k] is not None else f"agent {k} (seed {configs[k].seed})"
            c = configs[k]
            kept = f"its files keep epoch {epoch - 1}" if epoch > 1 else "no epoch of it was saved"
            raise DivergedError(f"{where}: training diverged in epoch {epoch}: the epoch's mean {name} is {value} "
                                f"(learning rates: actor {c.actor_lr:g}, critic {c.critic_lr:g}); {kept}")


def train_epochs(learner, configs, n: int, until: int, *, validates, folders, fingerprints, progress: bool = True,
                 desc: str = "ddpg") -> list[dict]:
    """The one epoch loop of both trainers: ``learner``'s K members (``AgentLearner`` or
    ``singlib.ensemble.EnsembleLearner``), all at the same epoch, trained up to epoch ``until``.

    configs, validates, folders, fingerprints: one per member (validate, folder and fingerprint may be None).
    A member with a folder resumes from its last.pt (all must resume, or none; the caller settles them first) and
    gets, after every epoch, the files of ``write_epoch_checkpoint`` and, once every member has them,
    ``commit_epoch``'s; config.json is (re)written first. Member k's epoch e visits its transitions in
    ``epoch_order(configs[k], n, e)``, in batches of batch_size. A NaN or infinite loss stops the run with a
    ``DivergedError`` before that epoch's files are written. Returns the members' histories (LOG_COLUMNS).
    """
    k_members = learner.members
    histories = [empty_history() for _ in range(k_members)]
    best = [(-math.inf, 0) for _ in range(k_members)]
    start_epoch, resumed = 0, []
    for k, folder in enumerate(folders):
        if folder is None:
            continue
        last = Path(folder) / "last.pt"
        if last.exists():
            checkpoint = read_checkpoint(last, configs[k], learner.sizes, fingerprints[k])
            learner.load_member(k, checkpoint)
            histories[k], start_epoch = with_every_log_column(checkpoint.history), checkpoint.epoch
            best[k] = (checkpoint.best_score, checkpoint.best_epoch)
            resumed.append(k)
        write_run_config(Path(folder), configs[k], learner.sizes, n, fingerprints[k])
    if resumed and len(resumed) != k_members:
        raise ValueError("members of one group must all resume or all start fresh")

    batch_size = configs[0].batch_size
    steps_per_epoch = math.ceil(n / batch_size)
    device = learner.device
    bar = tqdm(total=steps_per_epoch * max(0, until - start_epoch), desc=desc, unit="step", disable=not progress)
    with flushed_denormals():             # Adam's moments fill with denormals, slow on the CPU (singlib.device)
        for epoch in range(start_epoch + 1, until + 1):
            start = time.perf_counter()
            # A fresh order every epoch, from a generator seeded by (seed, epoch): reproducible, and a
            # resumed run draws exactly the orders an uninterrupted one would have drawn.
            orders = torch.from_numpy(np.stack([epoch_order(c, n, epoch) for c in configs])).to(device)
            sums = torch.zeros(k_members, len(STAT_NAMES), dtype=torch.float64, device=device)
            for first in range(0, n, batch_size):
                sums += learner.step(orders[:, first:first + batch_size]).double()   # float64 sums of float32
                bar.update(1)
            means = (sums / steps_per_epoch).tolist()
            _check_finite(means, epoch, configs, folders)
            train_end = time.perf_counter()
            for k in range(k_members):
                agent = learner.member(k)
                score = float(validates[k](agent, epoch)) if validates[k] is not None else math.nan
                member_end = time.perf_counter()
                # A member's epoch time: its share of the batched steps plus its own validation.
                row = {"epoch": epoch, **dict(zip(STAT_NAMES, means[k], strict=True)), "validation": score,
                       "seconds": (train_end - start) / k_members + member_end - train_end}
                train_end = member_end
                for key in LOG_COLUMNS:
                    histories[k][key].append(row[key])
                improved = validates[k] is None or score > best[k][0]      # strict: the earliest epoch wins a tie
                if improved:
                    best[k] = (score if validates[k] is not None else -math.inf, epoch)
                if folders[k] is not None:
                    write_epoch_checkpoint(Path(folders[k]), agent, *learner.optimizer_states(k), histories[k],
                                           epoch, best[k][0], best[k][1], fingerprints[k], improved)
            for k, folder in enumerate(folders):     # every member's checkpoint is written: commit the epoch
                if folder is not None:
                    commit_epoch(Path(folder), histories[k])
            bar.set_postfix(epoch=epoch, critic=f"{np.mean([m[0] for m in means]):.4f}",
                            validation=f"{histories[0]['validation'][-1]:.3f}")
    bar.close()
    return histories


def train_ddpg(train_data: dict, config: DDPGConfig = DDPGConfig(), *,
               validate: Callable[[DDPGAgent, int], float] | None = None, checkpoint_dir=None,
               progress: bool = True, device="cpu", compile_step: bool = False):
    """Train an agent offline for config.epochs passes over train_data.

    train_data: dict of numpy arrays with N rows (see check_data / DATA_KEYS); done True only for
    real terminals, False for time-limit cuts (bootstrapped).
    validate: optional ``validate(agent, epoch) -> float`` called after every epoch, e.g. the
    success rate on validation scenes (not the evaluation scenes); higher is better.
    checkpoint_dir: optional folder. After every epoch it gets (all written atomically)
      last.pt   -- everything to resume: networks, optimiser states, history, best score (written as
                   last.pt.new first, then renamed: ``commit_epoch``);
      best.pt   -- the agent of the best validation score so far (earliest on ties), or of the last
                   epoch without a validate callback; load with load_agent or load_actor;
      log.csv   -- one row per epoch, columns LOG_COLUMNS;
      config.json -- the config (seed included) and the data fingerprint.
    If checkpoint_dir/last.pt exists, training resumes after its epoch. The config must match
    except for ``epochs`` and the data must be the same (else ValueError). Because the epoch-e
    shuffle is drawn from numpy.random.default_rng([seed, e]) and the optimiser states are saved,
    a resumed run gives the same weights as an uninterrupted one. A NaN or infinite loss stops training with a
    one-line ``DivergedError`` (a ValueError) naming the epoch; the files keep the epoch before.

    device: 'cpu' (default), 'cuda' or 'auto' (``singlib.device.resolve_device``). The weights are drawn on
    the CPU either way (the same initial agent on every device); the files always hold CPU tensors.
    compile_step: the step compiled (``singlib.compiled_step``, ``--compile``): the same arithmetic to float
    rounding, not the same bits; like the device, it is not recorded in the files.

    The epochs are ``train_epochs``'s, the step ``ddpg_step``'s: the same loop and update as the batched trainer
    (``singlib.ensemble``), here with one agent of ``nn.Linear`` layers.

    Returns (agent, history): the agent after the last epoch (best.pt holds the chosen one) and a
    dict of per-epoch lists with keys LOG_COLUMNS (validation NaN without a callback).
    """
    n = check_data(train_data, config)
    learner = AgentLearner(config, train_data, device, compile_step)
    folder = Path(checkpoint_dir) if checkpoint_dir is not None else None
    fingerprint = data_fingerprint(train_data) if folder is not None else None
    settle_checkpoints([folder])
    [history] = train_epochs(learner, [config], n, config.epochs, validates=[validate], folders=[folder],
                             fingerprints=[fingerprint], progress=progress)
    return learner.member(0), history


# ------------------------------------------------------------------------------------------------
# Agent and actor files
# ------------------------------------------------------------------------------------------------

def save_agent(path, agent: DDPGAgent, extra: dict | None = None) -> Path:
    """Actor, critic and targets + config + metadata in one file, atomically (no optimiser state)."""
    return atomic_torch_save({"format": AGENT_FORMAT, "config": saved_config(agent.config, agent.sizes),
                              "networks": agent.state_dict(), "extra": plain(extra or {}),
                              "torch_version": str(torch.__version__)}, path)


def load_agent(path) -> DDPGAgent:
    """Read save_agent's file (e.g. best.pt) -> DDPGAgent. Clear ValueError / FileNotFoundError naming the file."""
    payload = load_torch_file(path, AGENT_FORMAT, "DDPG agent", REGENERATE_AGENT)
    try:
        agent = DDPGAgent(*read_saved_config(payload["config"]))
        agent.load_state_dict(payload["networks"])
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise ValueError(f"{path}: DDPG agent file is inconsistent: {type(error).__name__}: {error}") from None
    agent.extra = payload.get("extra", {})
    return agent


def save_actor(path, agent: DDPGAgent, extra: dict | None = None) -> Path:
    """The actor alone (~2.6 MB at 3 x 512) + the training config + metadata, atomically.

    extra: JSON-like metadata, e.g. {"reward": "rl_les", "epoch": 37, "autoencoder": "ae.pt"}.
    """
    weights = {k: v.detach().to("cpu", copy=True) for k, v in agent.actor.state_dict().items()}
    return atomic_torch_save({"format": ACTOR_FORMAT, "config": saved_config(agent.config, agent.sizes),
                              "actor": weights,
                              "extra": plain(extra or {}), "torch_version": str(torch.__version__)}, path)


class LoadedActor(NamedTuple):
    """What load_actor returns; unpacks as (actor, config, extra). ``actor.act(obs)`` gives actions."""

    actor: Actor
    config: DDPGConfig
    extra: dict


def load_actor(path) -> LoadedActor:
    """Read an actor file (save_actor), or the actor out of an agent file (best.pt) -> LoadedActor.

    Raises FileNotFoundError if missing, ValueError naming the file if corrupt, of another format
    version, or inconsistent with its config.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"actor file not found: {path}")
    try:
        payload = load_torch_file(path, ACTOR_FORMAT, "actor", REGENERATE_ACTOR)
        weights = payload.get("actor")
    except ValueError as actor_error:
        try:
            payload = load_torch_file(path, AGENT_FORMAT, "actor", REGENERATE_ACTOR)
        except ValueError:
            raise actor_error from None
        weights = payload["networks"]["actor"]
    try:
        config, sizes = read_saved_config(payload["config"])
        actor = Actor(config, sizes)
        actor.load_state_dict(weights)
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise ValueError(f"{path}: actor file is inconsistent: {type(error).__name__}: {error}") from None
    actor.eval()
    return LoadedActor(actor, config, payload.get("extra", {}))


# ------------------------------------------------------------------------------------------------
# Learning curves
# ------------------------------------------------------------------------------------------------

def read_log(path) -> dict:
    """log.csv -> history dict of per-epoch float lists (keys LOG_COLUMNS present in the file).

    The log is checked against its digest first (ValueError naming the file if it does not match).
    """
    verify_digest(path, "training log", "train the agent again (`singlib train`)")
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: log has no epochs")
    return {k: [float(r[k]) if r[k] != "" else math.nan for r in rows] for k in rows[0]}
