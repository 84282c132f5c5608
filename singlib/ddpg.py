"""Asymmetric, offline DDPG: the actor sees the image latent, the critic sees the simulator's full state.

Read top to bottom: the networks, the update written once as small functions on tensors (the critic target,
the critic loss, the actor loss with its pre-activation penalty, the soft update, and ``ddpg_step`` calling
them), the data checks, the one epoch loop with checkpoints and resume (``train_epochs``; ``train_ddpg`` for
one agent), the agent files, the training log. ``singlib.ensemble`` runs the same update and loop on K agents
stacked into one batched model.

Offline: the agent learns from a fixed dataset of uniformly random pushes (the paper's section IV-B) and never
collects new transitions, so there is no exploration noise and no replay buffer. An "epoch" is one
pass over the dataset in a fresh random order.

Asymmetric (Pinto et al. 2018): the actor mu(o) gets o = the standardised AE latent of V followed by
the 4 edge distances (what a robot could observe); the critic Q(s, a) gets s = the 144-d full state
(poses and sizes from the simulator), which is only needed at training time. The shipped models are
actors only.

Differences from the authors' code (summarised in environment.md, "Deviations from the paper and from the
authors' code"), and why:

* polyak: the default is the paper's wording read conventionally, theta' <- 0.999 theta' + 0.001 theta.
  The released code gives 0.999 to the *online* weights (effectively no target network); that is
  ``polyak_convention="authors"``.
* The target networks start as exact copies of the online ones (the code builds them separately
  with their own random weights and never copies them).
* batch 32 and 50 epochs as in the paper (the code ran its defaults: batch 8, 100 epochs).
* The dataset is reshuffled every epoch (the code's DataLoader used one fixed order).
* The checkpoint is chosen on a validation callback, which should run scenes that are not the
  evaluation scenes (the code appears to have picked on the test scenes).

Weight initialisation is PyTorch's default, U(+-1/sqrt(fan_in)) for weights and biases, which is
what the code's explicit init of layers 2-4 amounts to.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm.auto import tqdm

from .config import DDPGConfig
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

DATA_KEYS = ("actor_obs", "full_state", "action", "reward", "done", "next_actor_obs", "next_full_state")
"""The arrays a training dataset must hold (more keys are ignored)."""
IMITATION_KEY = "heuristic_action"
"""The extra array of a dataset for an agent that imitates a heuristic: its action a_h (N, 2) on every state."""


# ------------------------------------------------------------------------------------------------
# Networks
# ------------------------------------------------------------------------------------------------

def mlp(sizes) -> nn.Sequential:
    """Linear layers of the given sizes with ReLU between them and no activation after the last."""
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """mu(o): actor observation (B, actor_dim) -> action (B, action_dim) in (-1, 1) (tanh)."""

    def __init__(self, config: DDPGConfig):
        super().__init__()
        self.net = mlp([config.actor_dim, *config.hidden, config.action_dim])

    def preactivation(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, actor_dim) -> (B, action_dim), the output before tanh (what the penalty looks at)."""
        return self.net(obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))

    def act(self, actor_obs) -> np.ndarray:
        """numpy (actor_dim,) -> float32 (action_dim,), or (B, actor_dim) -> (B, action_dim). No noise."""
        obs = np.asarray(actor_obs, np.float32)
        width = self.net[0].in_features
        if obs.shape[-1:] != (width,) or obs.ndim not in (1, 2):
            raise ValueError(f"actor_obs must have shape ({width},) or (B, {width}), got {obs.shape}")
        with torch.no_grad():
            return self(torch.from_numpy(obs).to(self.net[0].weight.device)).cpu().numpy()


class Critic(nn.Module):
    """Q(s, a): state (B, critic_state_dim) and action (B, action_dim) -> (B,), linear output.

    The state is the full state (default) or, with critic_input='actor', the actor's observation.
    """

    def __init__(self, config: DDPGConfig):
        super().__init__()
        self.net = mlp([config.critic_state_dim + config.action_dim, *config.hidden, 1])

    def forward(self, full_state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        # squeeze to (B,): a (B, 1) Q against a (B,) target would broadcast to (B, B) in the MSE
        return self.net(torch.cat([full_state, action], dim=-1)).squeeze(-1)


class DDPGAgent:
    """The four networks and the config. ``act`` is what a policy needs; the rest is for training.

    actor, critic: online networks. actor_target, critic_target: the trailing copies used only in
    the critic's target; they start as exact copies (the authors' code did not copy them).
    """

    def __init__(self, config: DDPGConfig = DDPGConfig()):
        self.config = config
        with torch.random.fork_rng(devices=[]):        # seeded init that leaves the caller's RNG alone
            torch.manual_seed(config.seed)
            self.actor = Actor(config)
            self.critic = Critic(config)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.extra: dict = {}
        """Metadata read from an agent file (load_agent), e.g. {'epoch': 37, 'validation': 0.82}."""

    def act(self, actor_obs) -> np.ndarray:
        """Deterministic action: (actor_dim,) -> float32 (action_dim,), or (B, actor_dim) -> (B, action_dim)."""
        return self.actor.act(actor_obs)

    def q_value(self, critic_state, action) -> np.ndarray:
        """Online critic: (critic_state_dim,), (action_dim,) -> float32 scalar array; or batches (B, .) -> (B,).

        critic_state is the full state, or the actor observation with critic_input='actor'.
        """
        s, a = np.asarray(critic_state, np.float32), np.asarray(action, np.float32)
        c = self.config
        width = c.critic_state_dim
        if s.shape[-1:] != (width,) or a.shape[-1:] != (c.action_dim,) or s.shape[:-1] != a.shape[:-1]:
            raise ValueError(f"critic state (..., {width}) and action (..., {c.action_dim}) must share "
                             f"leading dims, got {s.shape} and {a.shape}")
        device = self.critic.net[0].weight.device
        with torch.no_grad():
            return self.critic(torch.from_numpy(s).to(device), torch.from_numpy(a).to(device)).cpu().numpy()

    def networks(self) -> dict:
        return {"actor": self.actor, "critic": self.critic,
                "actor_target": self.actor_target, "critic_target": self.critic_target}

    def state_dict(self) -> dict:
        """A copy of the four networks' weights, on the CPU (what the agent and checkpoint files hold)."""
        return {name: {k: v.detach().to("cpu", copy=True) for k, v in net.state_dict().items()}
                for name, net in self.networks().items()}

    def to(self, device) -> DDPGAgent:
        """Move the four networks to a torch device (in place); returns the agent."""
        for net in self.networks().values():
            net.to(device)
        return self

    def load_state_dict(self, state: dict) -> None:
        for name, net in self.networks().items():
            net.load_state_dict(state[name])


# ------------------------------------------------------------------------------------------------
# The DDPG update, written once: small functions on tensors of one agent (B rows) or of K stacked agents
# (K, B rows). singlib.ensemble runs exactly these on its stacked networks.
# ------------------------------------------------------------------------------------------------

STAT_NAMES = ("critic_loss", "actor_loss", "mean_q", "penalty", "preactivation", "imitation")
"""The statistics of one DDPG step (``ddpg_step``), in column order; log.csv averages them over an epoch."""


def unused_stats(config: DDPGConfig) -> frozenset:
    """The STAT_NAMES a config's step does not compute (NaN): the critic's under behaviour cloning, the imitation
    loss without a heuristic to imitate."""
    unused = {"critic_loss", "mean_q"} if config.method == "bc" else set()
    return frozenset(unused | ({"imitation"} if config.imitation == "none" else set()))


def critic_target(reward: torch.Tensor, done: torch.Tensor, next_actor_obs: torch.Tensor,
                  next_full_state: torch.Tensor, actor_target: Actor, critic_target_net: Critic,
                  gamma: float) -> torch.Tensor:
    """y = r + gamma (1 - done) Q'(s'_full, mu'(o')), shape (B,), no gradient.

    reward (B,), done (B,) float 1.0 / 0.0, next_actor_obs (B, actor_dim), next_full_state (B, full_dim);
    or all with a leading member axis K (K, B, ...) and the stacked networks of ``singlib.ensemble``.

    done must be 1 only for REAL terminals (singulated, target fell, invalid push): nothing follows
    them, so y = r. An episode cut at max_steps (time limit, truncation) is NOT terminal -- the scene
    could go on -- so done = 0 there and the value of s' is bootstrapped. Marking time-outs as done
    would teach the critic that the 15th push ends the world, which the state cannot tell it.
    The next state is that of the actor's *target* network acting, in the critic's (full) state.
    """
    with torch.no_grad():
        next_q = critic_target_net(next_full_state, actor_target(next_actor_obs))
        return reward + gamma * (1.0 - done) * next_q


def critic_loss(q: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Mean squared error of Q(s, a) against the target y over the batch: (B,) -> scalar, (K, B) -> (K,)."""
    return (q - y).pow(2).mean(-1)


def preactivation_magnitude(preact: torch.Tensor) -> torch.Tensor:
    """m = mean |preact| over the batch and action dims: (B, action_dim) -> scalar, (K, B, action_dim) -> (K,)."""
    return preact.abs().mean((-2, -1))


def preactivation_penalty(preact: torch.Tensor, weight: float = 0.05, threshold: float = 1.0) -> torch.Tensor:
    """weight * (m - threshold)^2 if m > threshold else 0, with m = mean |preact| over batch and action dims.

    preact: (B, action_dim) actor output before tanh -> a scalar tensor (differentiable); (K, B, action_dim) of
    K stacked agents -> (K,), one penalty each. Without it the actor can push its pre-activations deep into
    tanh's flat tails, where the gradient of Q through tanh vanishes (code: btg OffpolicyDDPG.learn).
    """
    return weight * F.relu(preactivation_magnitude(preact) - threshold) ** 2


def imitation_distance(action: torch.Tensor, heuristic_action: torch.Tensor) -> torch.Tensor:
    """d(a, a_h)^2 = |u(a0) - u(a0_h)|^2 + (a1 - a1_h)^2 with u(x) = (cos pi x, sin pi x): (..., 2) -> (...).

    The push angle is pi a0, so a0 = -1 and a0 = +1 are one direction: the angle part is the squared chord between
    the two push directions on the unit circle, 2 - 2 cos(pi (a0 - a0_h)), in [0, 4] (~ (pi da0)^2 when close).
    A plain (a0 - a0_h)^2 would call two pushes at +-pi far apart, and an actor regressed on it would answer
    "straight back" (a0 = 0) to a heuristic that says "+-pi". The distance part a1 (in [-1, 1]) is plain, [0, 4].
    """
    angle = math.pi * (action[..., 0] - heuristic_action[..., 0])
    return 2.0 * (1.0 - torch.cos(angle)) + (action[..., 1] - heuristic_action[..., 1]).pow(2)


def imitation_loss(action: torch.Tensor, heuristic_action: torch.Tensor) -> torch.Tensor:
    """Mean ``imitation_distance`` over the batch: (B, 2), (B, 2) -> scalar; (K, B, 2), (K, B, 2) -> (K,)."""
    return imitation_distance(action, heuristic_action).mean(-1)


def actor_loss(q_of_policy: torch.Tensor | None, preact: torch.Tensor, weight: float = 0.05,
               threshold: float = 1.0, imitation: torch.Tensor | None = None,
               imitation_weight: float | torch.Tensor = 0.0) -> torch.Tensor:
    """-mean_B Q(s, mu(o)) + imitation_weight * imitation + the pre-activation penalty: (B,), (B, A) -> scalar;
    (K, B), (K, B, A) -> (K,).

    q_of_policy None: no Q term (behaviour cloning). imitation: ``imitation_loss`` of the actor's actions, scalar or
    (K,), or None; imitation_weight: lambda, a float or one per member (K,)."""
    loss = preactivation_penalty(preact, weight, threshold)
    if q_of_policy is not None:
        loss = loss - q_of_policy.mean(-1)
    if imitation is not None:
        loss = loss + imitation_weight * imitation
    return loss


def polyak_fraction(polyak: float, convention: str = "conventional") -> float:
    """The fraction of the way a target moves toward the online network in one ``soft_update``.

    conventional: 1 - polyak (the target keeps 0.999 of ITSELF: a slow average of the online net);
    authors: polyak (the target takes 0.999 of the ONLINE net: almost no lag).
    """
    if convention == "conventional":
        return 1.0 - polyak
    if convention == "authors":
        return polyak
    raise ValueError(f"convention must be 'conventional' or 'authors', got {convention!r}")


def soft_update(target, online, polyak: float, convention: str = "conventional") -> float:
    """Move every target parameter toward the online one, in place; returns the fraction moved.

    target, online: modules (their parameters, in order) or equal-length sequences of tensors.
    conventional: theta' <- polyak * theta' + (1 - polyak) * theta   (moves 1 - polyak = 0.001 of the way)
    authors:      theta' <- polyak * theta  + (1 - polyak) * theta'  (moves polyak = 0.999 of the way)
    Both are theta' <- theta' + fraction * (theta - theta'), i.e. ``lerp_``.
    """
    fraction = polyak_fraction(polyak, convention)
    targets = list(target.parameters()) if isinstance(target, nn.Module) else list(target)
    onlines = list(online.parameters()) if isinstance(online, nn.Module) else list(online)
    if len(targets) != len(onlines):
        raise ValueError(f"target has {len(targets)} parameter tensors but online has {len(onlines)}")
    with torch.no_grad():
        torch._foreach_lerp_(targets, onlines, fraction)     # one call for all tensors: the same as a lerp_ loop
    return fraction


class Batch(NamedTuple):
    """Float32 tensors, B rows: actor_obs (B, actor_dim), full_state (B, 144), action (B, 2), reward (B,),
    done (B,) 1.0 for real terminals, next_actor_obs (B, actor_dim), next_full_state (B, 144), and for an agent
    that imitates a heuristic heuristic_action (B, 2), its action on the state (else None).
    K stacked agents: the same with a leading member axis, (K, B, ...)."""

    actor_obs: torch.Tensor
    full_state: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    done: torch.Tensor
    next_actor_obs: torch.Tensor
    next_full_state: torch.Tensor
    heuristic_action: torch.Tensor | None = None


def make_optimizers(agent: DDPGAgent):
    """(actor_optimizer, critic_optimizer): Adam. The fused CPU kernel is ~1.5x faster per step here.

    Fused Adam is right only because autograd creates the gradients (with the parameters' strides): torch 2.13's
    CPU fused kernel gives wrong updates for a gradient whose strides differ from its parameter's.
    """
    c = agent.config
    return (torch.optim.Adam(agent.actor.parameters(), lr=c.actor_lr, fused=True),
            torch.optim.Adam(agent.critic.parameters(), lr=c.critic_lr, fused=True))


def ddpg_step(nets, actor_opt, critic_opt, batch: Batch, config: DDPGConfig,
              imitation_weight: float | torch.Tensor | None = None) -> torch.Tensor:
    """One DDPG step: the critic, then the actor (against the just-updated critic), then both targets.

    nets: anything with ``actor`` (with ``preactivation``), ``critic(state, action)``, ``actor_target`` and
    ``critic_target``: a ``DDPGAgent`` (batch of B rows) or ``singlib.ensemble.EnsembleNetworks`` (K stacked
    agents, batch (K, B, ...)). imitation_weight: lambda of DDPG+BC (default ``config.imitation_weight``; one per
    member, (K,), for stacked agents). Returns the statistics STAT_NAMES, no gradient: (6,), or (K, 6) -- the
    losses (the actor's includes the penalty and the imitation term), mean Q(s, a) of the dataset actions before
    the step, the penalty, m = mean |pre-tanh| and the imitation loss (NaN where ``unused_stats``).

    ``config.method == "bc"`` (behaviour cloning): the actor step alone, on the imitation loss; no critic or
    target is updated.
    """
    c = config
    cloning = c.method == "bc"
    if cloning:
        critic_losses = q_mean = torch.full(batch.reward.shape[:-1], math.nan, device=batch.reward.device)
    else:
        # 1. Critic: regress Q(s, a) on the bootstrapped target (see critic_target for done vs time limit).
        y = critic_target(batch.reward, batch.done, batch.next_actor_obs, batch.next_full_state,
                          nets.actor_target, nets.critic_target, c.gamma)
        q = nets.critic(batch.full_state, batch.action)
        critic_losses, q_mean = critic_loss(q, y), q.mean(-1)
        critic_opt.zero_grad(set_to_none=True)
        critic_losses.sum().backward()        # stacked agents share no weight: each gets its own loss's gradient
        critic_opt.step()

    # 2. Actor: maximise Q(s, mu(o)) with the critic as updated in step 1 (code's order), and/or stay near the
    #    heuristic's action. The gradient goes to the actor's weights only (``inputs``): the critic is not changed
    #    by the actor's loss.
    preact = nets.actor.preactivation(batch.actor_obs)
    action = torch.tanh(preact)
    imitation = None if c.imitation == "none" else imitation_loss(action, batch.heuristic_action)
    weight = 1.0 if cloning else c.imitation_weight if imitation_weight is None else imitation_weight
    actor_losses = actor_loss(None if cloning else nets.critic(batch.full_state, action), preact,
                              c.preactivation_weight, c.preactivation_threshold, imitation, weight)
    actor_opt.zero_grad(set_to_none=True)
    actor_losses.sum().backward(inputs=list(nets.actor.parameters()))
    actor_opt.step()

    if not cloning:
        # 3. Targets trail the online networks (direction: see soft_update and polyak_convention).
        soft_update(nets.actor_target, nets.actor, c.polyak, c.polyak_convention)
        soft_update(nets.critic_target, nets.critic, c.polyak, c.polyak_convention)

    with torch.no_grad():
        return torch.stack([critic_losses, actor_losses, q_mean,
                            preactivation_penalty(preact, c.preactivation_weight, c.preactivation_threshold),
                            preactivation_magnitude(preact),
                            torch.full_like(actor_losses, math.nan) if imitation is None else imitation], -1)


def update(agent: DDPGAgent, actor_opt, critic_opt, batch: Batch) -> dict:
    """``ddpg_step`` of one agent, its statistics as floats: critic_loss, actor_loss (includes the penalty),
    mean_q (mean Q(s, a) of the dataset actions, before the step), penalty, preactivation (m = mean |pre-tanh|),
    imitation (the imitation loss, NaN without a heuristic)."""
    return dict(zip(STAT_NAMES, ddpg_step(agent, actor_opt, critic_opt, batch, agent.config).tolist(), strict=True))


# ------------------------------------------------------------------------------------------------
# Data
# ------------------------------------------------------------------------------------------------

def check_data(data: dict, config: DDPGConfig) -> int:
    """Validate a dataset dict of numpy arrays against the config; returns the number of rows N.

    actor_obs, next_actor_obs (N, actor_dim); full_state, next_full_state (N, full_state_dim);
    action (N, action_dim) in [-1, 1]; reward (N,); done (N,) bool (or 0/1). All finite.
    """
    missing = [k for k in DATA_KEYS if k not in data]
    if missing:
        raise ValueError(f"training data is missing arrays {missing}; it needs {list(DATA_KEYS)}")
    n = len(data["reward"])
    widths = {"actor_obs": config.actor_dim, "next_actor_obs": config.actor_dim,
              "full_state": config.full_state_dim, "next_full_state": config.full_state_dim,
              "action": config.action_dim}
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
        if a.shape != (n, config.action_dim):
            raise ValueError(f"data[{IMITATION_KEY!r}] must have shape {(n, config.action_dim)}, got {a.shape}")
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


def to_tensors(data: dict, device="cpu") -> Batch:
    """The DATA_KEYS arrays of a dataset dict (N rows), and its IMITATION_KEY array if it has one, as one float32
    Batch of tensors on ``device``."""
    keys = (*DATA_KEYS, *((IMITATION_KEY,) if IMITATION_KEY in data else ()))
    return Batch(*(torch.as_tensor(np.asarray(data[k], np.float32)).to(device) for k in keys))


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


def _comparable(config_dict: dict) -> dict:
    # epochs may grow on resume ("train 10 more"); everything else must match. Fields added to the config
    # later take their defaults in a checkpoint that predates them.
    full = DDPGConfig.from_dict(config_dict).to_dict()
    return {k: v for k, v in full.items() if k != "epochs"}


def critic_view(data: dict, config: DDPGConfig) -> dict:
    """The training arrays as the critic should see them: unchanged, or with critic_input='actor' the
    full_state / next_full_state replaced by actor_obs / next_actor_obs (views, no copies)."""
    if config.critic_input == "actor":
        return {**data, "full_state": data["actor_obs"], "next_full_state": data["next_actor_obs"]}
    return data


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


def read_checkpoint(last: Path, config: DDPGConfig, fingerprint: str) -> Checkpoint:
    """Read last.pt for resuming a run of this config on this data (fingerprint); one-line ValueError naming the
    file if it was trained with another config (``epochs`` may differ), on other data, or is inconsistent."""
    ck = load_torch_file(last, CHECKPOINT_FORMAT, "DDPG checkpoint", REGENERATE_CHECKPOINT)
    try:
        saved = ck["config"]
        if _comparable(saved) != _comparable(config.to_dict()):
            diff = sorted(k for k, v in _comparable(config.to_dict()).items() if saved.get(k) != v)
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


def write_run_config(folder: Path, config: DDPGConfig, rows: int, fingerprint: str) -> None:
    """folder/config.json: the config (seed included), the number of rows and the data fingerprint."""
    atomic_write_json(folder / "config.json", {
        "format": CHECKPOINT_FORMAT, "config": config.to_dict(), "seed": config.seed,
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
        "format": CHECKPOINT_FORMAT, "config": agent.config.to_dict(), "epoch": epoch,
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
    """

    members = 1

    def __init__(self, config: DDPGConfig, train_data: dict, device="cpu"):
        self.config, self.device = config, resolve_device(device)
        self.agent = DDPGAgent(config).to(self.device)
        self.actor_opt, self.critic_opt = make_optimizers(self.agent)
        self.data = to_tensors(critic_view(train_data, config), self.device)

    def step(self, idx: torch.Tensor) -> torch.Tensor:
        """One ``ddpg_step`` on the rows idx (1, B) -> statistics (1, 6), columns STAT_NAMES."""
        batch = Batch(*(None if t is None else t.index_select(0, idx[0]) for t in self.data))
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
            checkpoint = read_checkpoint(last, configs[k], fingerprints[k])
            learner.load_member(k, checkpoint)
            histories[k], start_epoch = with_every_log_column(checkpoint.history), checkpoint.epoch
            best[k] = (checkpoint.best_score, checkpoint.best_epoch)
            resumed.append(k)
        write_run_config(Path(folder), configs[k], n, fingerprints[k])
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
               progress: bool = True, device="cpu"):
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

    The epochs are ``train_epochs``'s, the step ``ddpg_step``'s: the same loop and update as the batched trainer
    (``singlib.ensemble``), here with one agent of ``nn.Linear`` layers.

    Returns (agent, history): the agent after the last epoch (best.pt holds the chosen one) and a
    dict of per-epoch lists with keys LOG_COLUMNS (validation NaN without a callback).
    """
    n = check_data(train_data, config)
    learner = AgentLearner(config, train_data, device)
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
    return atomic_torch_save({"format": AGENT_FORMAT, "config": agent.config.to_dict(),
                              "networks": agent.state_dict(), "extra": plain(extra or {}),
                              "torch_version": str(torch.__version__)}, path)


def load_agent(path) -> DDPGAgent:
    """Read save_agent's file (e.g. best.pt) -> DDPGAgent. Clear ValueError / FileNotFoundError naming the file."""
    payload = load_torch_file(path, AGENT_FORMAT, "DDPG agent", REGENERATE_AGENT)
    try:
        agent = DDPGAgent(DDPGConfig.from_dict(payload["config"]))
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
    return atomic_torch_save({"format": ACTOR_FORMAT, "config": agent.config.to_dict(), "actor": weights,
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
        config = DDPGConfig.from_dict(payload["config"])
        actor = Actor(config)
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
