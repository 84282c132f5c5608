"""Asymmetric, offline DDPG: the actor sees the image latent, the critic sees the simulator's full state.

Read top to bottom: the networks, the update written once as small functions on tensors (the critic target,
the critic loss, the actor loss with its pre-activation penalty, the soft update, and ``ddpg_step`` calling
them), and the dataset as a batch of tensors. This module is the algorithm alone (torch and the config); the
training around it -- the epoch loop, checkpoints, resume, the agent files and the log -- is
``singlib.ddpg_training``. ``singlib.ensemble`` runs the same update and loop on K agents stacked into one batched
model.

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
import math
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .config import DEFAULT_SIZES, DDPGConfig, NetworkSizes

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

    def __init__(self, config: DDPGConfig, sizes: NetworkSizes = DEFAULT_SIZES):
        super().__init__()
        self.net = mlp([sizes.actor_dim, *config.hidden, sizes.action_dim])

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

    def __init__(self, config: DDPGConfig, sizes: NetworkSizes = DEFAULT_SIZES):
        super().__init__()
        self.net = mlp([sizes.critic_state_dim(config) + sizes.action_dim, *config.hidden, 1])

    def forward(self, full_state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        # squeeze to (B,): a (B, 1) Q against a (B,) target would broadcast to (B, B) in the MSE
        return self.net(torch.cat([full_state, action], dim=-1)).squeeze(-1)


class DDPGAgent:
    """The four networks, the config and the sizes. ``act`` is what a policy needs; the rest is for training.

    sizes: the widths the data set (``singlib.ddpg_training.data_sizes``; default: those of the default data).
    actor, critic: online networks. actor_target, critic_target: the trailing copies used only in
    the critic's target; they start as exact copies (the authors' code did not copy them).
    """

    def __init__(self, config: DDPGConfig = DDPGConfig(), sizes: NetworkSizes = DEFAULT_SIZES):
        self.config, self.sizes = config, NetworkSizes(*sizes)
        with torch.random.fork_rng(devices=[]):        # seeded init that leaves the caller's RNG alone
            torch.manual_seed(config.seed)
            self.actor = Actor(config, self.sizes)
            self.critic = Critic(config, self.sizes)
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
        width, action_dim = self.sizes.critic_state_dim(self.config), self.sizes.action_dim
        if s.shape[-1:] != (width,) or a.shape[-1:] != (action_dim,) or s.shape[:-1] != a.shape[:-1]:
            raise ValueError(f"critic state (..., {width}) and action (..., {action_dim}) must share "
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
        for target_tensor, online_tensor in zip(targets, onlines, strict=True):
            target_tensor.lerp_(online_tensor, fraction)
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
    """(actor_optimizer, critic_optimizer): Adam, with torch's fused CPU kernel (faster per step than its for-loop
    one: docs/performance-history.md, "The batched trainer").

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


def to_tensors(data: dict, device="cpu") -> Batch:
    """The DATA_KEYS arrays of a dataset dict (N rows), and its IMITATION_KEY array if it has one, as one float32
    Batch of tensors on ``device``."""
    keys = (*DATA_KEYS, *((IMITATION_KEY,) if IMITATION_KEY in data else ()))
    return Batch(*(torch.as_tensor(np.asarray(data[k], np.float32)).to(device) for k in keys))


def critic_view(data: dict, config: DDPGConfig) -> dict:
    """The training arrays as the critic should see them: unchanged, or with critic_input='actor' the
    full_state / next_full_state replaced by actor_obs / next_actor_obs (views, no copies)."""
    if config.critic_input == "actor":
        return {**data, "full_state": data["actor_obs"], "next_full_state": data["next_actor_obs"]}
    return data
