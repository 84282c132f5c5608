"""K DDPG agents trained at once as one batched model: the same agents as ``singlib.ddpg.train_ddpg``, faster.

Why. A batch-32 step of one agent (3 x 512 networks) is too small to keep a CPU core busy: per-operation
overhead, the optimiser and the target update take as long as the matrix multiplies. Stacking the weights of K
agents into (K, in, out) tensors turns each layer of all K agents into ONE ``torch.baddbmm``, the K optimiser
steps into one fused Adam step over the stacked tensors, and the K target updates into one ``_foreach_lerp_``.
Each agent keeps its own initial weights, its own data order and its own reward.

The contract with the single-agent trainer (``singlib.ddpg``), member by member, for member k with config k:

* initial weights: those of ``DDPGAgent(config_k)`` (drawn under ``torch.manual_seed(config_k.seed)``),
  targets exact copies;
* data order: ``epoch_order(config_k, n, epoch)``, batches of ``batch_size`` in that order;
* one step: ``singlib.ddpg.update`` -- the critic on ``critic_target``'s y, then the actor (critic frozen) with
  the ``preactivation_penalty``, then ``soft_update`` of both targets in ``polyak_convention``;
* after every epoch: its own ``validate(agent, epoch)``, best (earliest on ties) / last checkpoints, log.csv and
  config.json in its own folder, in the single trainer's file formats (``write_epoch_files``), so that either
  trainer resumes the other's run, and ``singlib.agents`` / evaluation read the agents unchanged.

The weights agree with K separate ``train_ddpg`` runs to float rounding, not bit for bit: a batched matrix
multiply adds its products in another order than ``addmm`` (tests/test_ensemble.py measures the difference), and
both trainers flush denormal floats to zero (``singlib.device.flushed_denormals``: 2.6x faster steps once Adam's
moments hold them).
The same members in the same composition, on the same device and thread count, give the same bits every time.

All members must share one config except ``seed`` (one learning rate, one batch size, one schedule: the stacked
tensors take one optimiser step together), and one dataset except ``reward``.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from .ddpg import (
    CHECKPOINT_FORMAT,
    LOG_COLUMNS,
    Batch,
    DDPGAgent,
    _empty_history,
    _resume,
    _to_tensors,
    check_data,
    critic_view,
    data_fingerprint,
    epoch_order,
    make_optimizers,
    write_epoch_files,
    write_run_config,
)
from .config import DDPGConfig
from .device import flushed_denormals, resolve_device
from .files import load_torch_file

STAT_NAMES = ("critic_loss", "actor_loss", "mean_q", "penalty", "preactivation")
"""The per-step statistics of ``EnsembleNetworks.update``, in column order (the ones ``ddpg.update`` returns)."""


# ------------------------------------------------------------------------------------------------
# Stacked networks
# ------------------------------------------------------------------------------------------------

class StackedMLP(nn.Module):
    """K multilayer perceptrons of the same sizes as one module: (K, B, in) -> (K, B, out).

    Layer i has ``weight{i}`` (K, fan_in, fan_out) -- the transpose of ``nn.Linear.weight``, so that
    ``baddbmm(bias, x, weight)`` is x @ W^T + b of every member at once -- and ``bias{i}`` (K, fan_out).
    ReLU between layers, nothing after the last (as ``singlib.ddpg.mlp``). The parameters are registered in the
    order weight0, bias0, weight1, ..., the order of an ``nn.Sequential`` of Linear layers' parameters.
    """

    def __init__(self, sizes: Sequence[int], members: int):
        super().__init__()
        self.sizes, self.members = tuple(sizes), int(members)
        for i, (fan_in, fan_out) in enumerate(zip(self.sizes[:-1], self.sizes[1:], strict=True)):
            self.register_parameter(f"weight{i}", nn.Parameter(torch.zeros(members, fan_in, fan_out)))
            self.register_parameter(f"bias{i}", nn.Parameter(torch.zeros(members, fan_out)))

    def layers(self) -> list[tuple[nn.Parameter, nn.Parameter]]:
        return [(getattr(self, f"weight{i}"), getattr(self, f"bias{i}")) for i in range(len(self.sizes) - 1)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        layers = self.layers()
        for i, (weight, bias) in enumerate(layers):
            x = torch.baddbmm(bias.unsqueeze(1), x, weight)
            if i < len(layers) - 1:
                x = torch.relu(x)
        return x

    def set_member(self, k: int, net: nn.Sequential) -> None:
        """Copy an ``nn.Sequential`` of Linear layers (``singlib.ddpg.mlp``) into member k."""
        linears = [m for m in net if isinstance(m, nn.Linear)]
        with torch.no_grad():
            for (weight, bias), linear in zip(self.layers(), linears, strict=True):
                weight[k].copy_(linear.weight.T)
                bias[k].copy_(linear.bias)

    def get_member(self, k: int, net: nn.Sequential) -> None:
        """Copy member k into an ``nn.Sequential`` of Linear layers of the same sizes."""
        linears = [m for m in net if isinstance(m, nn.Linear)]
        with torch.no_grad():
            for (weight, bias), linear in zip(self.layers(), linears, strict=True):
                linear.weight.copy_(weight[k].T)
                linear.bias.copy_(bias[k])


def _member_view(stacked: torch.Tensor, k: int) -> torch.Tensor:
    """Member k of a stacked parameter (or of its optimiser state) in the shape of the single agent's tensor:
    (K, in, out) -> (out, in) (a transposed view), (K, out) -> (out,)."""
    return stacked[k].T if stacked.dim() == 3 else stacked[k]


class EnsembleNetworks:
    """The stacked actor, critic and their targets of K members, their two Adam optimisers, and one step.

    configs: one DDPGConfig per member, equal except ``seed``. Member k starts from ``DDPGAgent(configs[k])``.
    ``agents[k]`` is a single-agent ``DDPGAgent`` of member k on the CPU, kept for files and validation:
    ``sync_member(k)`` copies the stacked weights into it.
    """

    def __init__(self, configs: Sequence[DDPGConfig], device="cpu", fused: bool | None = None):
        self.configs = list(configs)
        if not self.configs:
            raise ValueError("an ensemble needs at least one member")
        check_compatible(self.configs)
        c = self.configs[0]
        self.config, self.members, self.device = c, len(self.configs), resolve_device(device)
        self.actor = StackedMLP([c.actor_dim, *c.hidden, c.action_dim], self.members)
        self.critic = StackedMLP([c.critic_state_dim + c.action_dim, *c.hidden, 1], self.members)
        self.agents = [DDPGAgent(config) for config in self.configs]        # the single trainer's initial weights
        for k, agent in enumerate(self.agents):
            self.actor.set_member(k, agent.actor.net)
            self.critic.set_member(k, agent.critic.net)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        # Fused Adam: the whole step in one kernel per tensor. It is correct here because autograd creates the
        # gradients (with the parameters' strides); torch 2.13's CPU fused kernel gives wrong updates for a
        # gradient whose strides differ from its parameter's, so never assign .grad from a view.
        fused = True if fused is None else fused
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr, fused=fused)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=c.critic_lr, fused=fused)
        # The single trainer's optimisers of each member, used only to read and write its checkpoint files.
        self._member_opts = [make_optimizers(agent) for agent in self.agents]

    # --- one step ----------------------------------------------------------------------------
    def update(self, batch: Batch) -> torch.Tensor:
        """One DDPG step of every member, each on its own rows: ``singlib.ddpg.update`` K times at once.

        batch: stacked Batch, actor_obs (K, B, actor_dim), full_state (K, B, critic state), action (K, B, 2),
        reward (K, B), done (K, B), next_* like the current ones. Returns (K, 5) statistics (no gradient), columns
        STAT_NAMES, each what ``ddpg.update`` returns for that member.
        """
        c = self.config
        # 1. Critic against y = r + gamma (1 - done) Q'(s', mu'(o')) (see ddpg.critic_target).
        with torch.no_grad():
            next_action = torch.tanh(self.actor_target(batch.next_actor_obs))
            next_q = self.critic_target(torch.cat([batch.next_full_state, next_action], -1)).squeeze(-1)
            y = batch.reward + c.gamma * (1.0 - batch.done) * next_q
        q = self.critic(torch.cat([batch.full_state, batch.action], -1)).squeeze(-1)
        critic_losses = (q - y).pow(2).mean(1)            # (K,): each member's F.mse_loss
        self.critic_opt.zero_grad(set_to_none=True)
        critic_losses.sum().backward()                    # members share no weight: the sum's gradient is each one's
        self.critic_opt.step()

        # 2. Actor against the just-updated critic; gradients for the actor's weights only (the critic is frozen).
        preact = self.actor(batch.actor_obs)              # (K, B, action_dim), before tanh
        magnitude = preact.abs().mean((1, 2))             # (K,) m of ddpg.preactivation_penalty
        penalty = c.preactivation_weight * torch.relu(magnitude - c.preactivation_threshold) ** 2
        actor_q = self.critic(torch.cat([batch.full_state, torch.tanh(preact)], -1)).squeeze(-1)
        actor_losses = -actor_q.mean(1) + penalty
        self.actor_opt.zero_grad(set_to_none=True)
        actor_losses.sum().backward(inputs=list(self.actor.parameters()))
        self.actor_opt.step()

        # 3. Both targets trail the online networks: one foreach lerp over every stacked tensor.
        fraction = 1.0 - c.polyak if c.polyak_convention == "conventional" else c.polyak
        with torch.no_grad():
            targets = [*self.actor_target.parameters(), *self.critic_target.parameters()]
            onlines = [*self.actor.parameters(), *self.critic.parameters()]
            torch._foreach_lerp_(targets, onlines, fraction)
        return torch.stack([critic_losses, actor_losses, q.mean(1), penalty, magnitude], 1).detach()

    # --- members <-> single agents -----------------------------------------------------------
    def _pairs(self):
        return ((self.actor, "actor"), (self.critic, "critic"), (self.actor_target, "actor_target"),
                (self.critic_target, "critic_target"))

    def sync_member(self, k: int) -> DDPGAgent:
        """Copy member k's stacked weights into ``agents[k]`` (CPU) and return it."""
        agent = self.agents[k]
        for stacked, name in self._pairs():
            stacked.get_member(k, getattr(agent, name).net)
        return agent

    def optimizer_states(self, k: int) -> tuple[dict, dict]:
        """Member k's (actor, critic) Adam state dicts, exactly as the single trainer's optimisers would hold them."""
        states = []
        for stacked_opt, member_opt in zip((self.actor_opt, self.critic_opt), self._member_opts[k], strict=True):
            template = member_opt.state_dict()            # param_groups with this member's hyperparameters
            params = stacked_opt.param_groups[0]["params"]
            state = {}
            for i, p in enumerate(params):
                if p in stacked_opt.state:
                    s = stacked_opt.state[p]
                    state[i] = {"step": s["step"].detach().to("cpu", copy=True),
                                "exp_avg": _member_view(s["exp_avg"], k).to("cpu", copy=True).contiguous(),
                                "exp_avg_sq": _member_view(s["exp_avg_sq"], k).to("cpu", copy=True).contiguous()}
            states.append({"state": state, "param_groups": template["param_groups"]})
        return states[0], states[1]

    def load_members(self, members: Sequence[int]) -> None:
        """Copy ``agents[k]`` and its single-trainer optimisers (as loaded by ``ddpg._resume``) into the stack."""
        for k in members:
            for stacked, name in self._pairs():
                stacked.set_member(k, getattr(self.agents[k], name).net)
        for which, stacked_opt in enumerate((self.actor_opt, self.critic_opt)):
            params = stacked_opt.param_groups[0]["params"]
            member_states = [self._member_opts[k][which].state_dict()["state"] for k in range(self.members)]
            have = [bool(s) for s in member_states]
            if not any(have):
                continue                                  # no member has taken a step yet
            if not all(have):
                raise ValueError("cannot stack the optimisers: some members have taken steps and others not")
            steps = {float(s[0]["step"]) for s in member_states}
            if len(steps) != 1:
                raise ValueError(f"cannot stack the optimisers: the members are at different steps {sorted(steps)}")
            state = {}
            for i, p in enumerate(params):
                stacked = {"step": member_states[0][i]["step"].clone()}
                for key in ("exp_avg", "exp_avg_sq"):
                    buffer = torch.zeros_like(p)
                    for k in range(self.members):
                        _member_view(buffer, k).copy_(member_states[k][i][key])
                    stacked[key] = buffer
                state[i] = stacked
            stacked_opt.load_state_dict({"state": state, "param_groups": stacked_opt.state_dict()["param_groups"]})


def check_compatible(configs: Sequence[DDPGConfig]) -> None:
    """ValueError unless the configs are equal apart from ``seed`` (what one stacked optimiser step needs)."""
    first = replace(configs[0], seed=0)
    for config in configs[1:]:
        if replace(config, seed=0) != first:
            diff = sorted(k for k, v in replace(config, seed=0).to_dict().items() if first.to_dict()[k] != v)
            raise ValueError(f"ensemble members must share one config except 'seed'; fields {diff} differ")


# ------------------------------------------------------------------------------------------------
# Data
# ------------------------------------------------------------------------------------------------

class StackedData:
    """The shared training arrays on the device, and each member's reward row.

    data: the dict ``train_ddpg`` takes (DATA_KEYS); rewards: one (N,) reward array per member (members with the
    same reward share a row). ``batch(idx)`` gathers a stacked Batch for (K, B) row indices.
    """

    def __init__(self, data: dict, rewards: Sequence[np.ndarray], config: DDPGConfig, device):
        view = critic_view(data, config)
        self.tensors = _to_tensors(view, device)
        unique, rows = [], []
        for reward in rewards:
            found = next((i for i, r in enumerate(unique) if r is reward or np.array_equal(r, reward)), None)
            if found is None:
                unique.append(reward)
                found = len(unique) - 1
            rows.append(found)
        self.reward_table = torch.as_tensor(np.stack([np.asarray(r, np.float32) for r in unique])).to(device)
        self.reward_rows = torch.as_tensor(rows, dtype=torch.long, device=device)

    def batch(self, idx: torch.Tensor) -> Batch:
        k, b = idx.shape
        flat = idx.reshape(-1)
        t = self.tensors

        def rows(x):
            return x.index_select(0, flat).view(k, b, *x.shape[1:])

        reward = self.reward_table[self.reward_rows.unsqueeze(1), idx]
        return Batch(rows(t.actor_obs), rows(t.full_state), rows(t.action), reward, rows(t.done),
                     rows(t.next_actor_obs), rows(t.next_full_state))


# ------------------------------------------------------------------------------------------------
# Training
# ------------------------------------------------------------------------------------------------

def _done_epochs(folder: Path | None) -> int:
    if folder is None or not (folder / "last.pt").exists():
        return 0
    return int(load_torch_file(folder / "last.pt", CHECKPOINT_FORMAT, "DDPG checkpoint").get("epoch", 0))


def train_ensemble(train_data: dict, configs: Sequence[DDPGConfig], *, rewards: Sequence[np.ndarray] | None = None,
                   validates: Sequence[Callable[[DDPGAgent, int], float] | None] | None = None,
                   checkpoint_dirs: Sequence | None = None, progress: bool = True, device="cpu",
                   fused: bool | None = None):
    """Train K agents together; member k is what ``train_ddpg(data_k, configs[k], validate=validates[k],
    checkpoint_dir=checkpoint_dirs[k])`` trains, with data_k = train_data with ``reward`` = rewards[k].

    train_data: the arrays ``train_ddpg`` takes (N rows, DATA_KEYS), shared by every member; rewards: optional
    per-member (N,) rewards (default: train_data['reward'] for all). configs: equal except ``seed``.
    validates, checkpoint_dirs: optional, one per member (None entries allowed). Each folder gets the single
    trainer's files after every epoch and resumes from its last.pt. If the members' folders hold different
    epochs (a run stopped between two members' files), the members behind train first, among themselves, up to
    the others, then all continue together.
    device: 'cpu', 'cuda' or 'auto'. fused: fused Adam (default True).

    Returns [(agent, history)] per member, as ``train_ddpg`` returns them.
    """
    configs = list(configs)
    k_members = len(configs)
    if k_members == 0:
        raise ValueError("train_ensemble needs at least one config")
    check_compatible(configs)
    rewards = list(rewards) if rewards is not None else [train_data["reward"]] * k_members
    validates = list(validates) if validates is not None else [None] * k_members
    folders = [Path(d) if d is not None else None for d in (checkpoint_dirs or [None] * k_members)]
    for name, values in (("rewards", rewards), ("validates", validates), ("checkpoint_dirs", folders)):
        if len(values) != k_members:
            raise ValueError(f"{name} has {len(values)} entries for {k_members} members")
    member_data = [{**train_data, "reward": reward} for reward in rewards]
    n = 0
    for data in member_data:
        n = check_data(data, configs[0])
    fingerprints = [data_fingerprint(data) if folder is not None else None
                    for data, folder in zip(member_data, folders, strict=True)]
    stacked_data = None
    if any(folder is None for folder in folders) and any(_done_epochs(folder) for folder in folders):
        raise ValueError("members without a checkpoint folder cannot train beside members that resume theirs")

    results: list = [None] * k_members
    while True:
        done = [_done_epochs(folder) for folder in folders]
        behind = [k for k in range(k_members) if done[k] < configs[k].epochs and results[k] is None]
        if not behind:
            break
        low = min(done[k] for k in behind)
        group = [k for k in behind if done[k] == low]
        ahead = [done[k] for k in behind if done[k] > low]
        until = min(ahead) if ahead else configs[0].epochs
        if stacked_data is None:
            stacked_data = _StackedDataCache(train_data, rewards, configs[0], device)
        trained = _train_group(stacked_data, [configs[k] for k in group], [rewards[k] for k in group],
                               [validates[k] for k in group], [folders[k] for k in group],
                               [fingerprints[k] for k in group], n, until, progress, device, fused)
        if not ahead:                                     # else: the group caught up; the next round reads the folders
            for k, result in zip(group, trained, strict=True):
                results[k] = result
    for k in range(k_members):
        if results[k] is None:                            # finished before this call: read it back like train_ddpg
            agent = DDPGAgent(configs[k])
            history = _empty_history()
            if folders[k] is not None and (folders[k] / "last.pt").exists():
                opts = make_optimizers(agent)
                history, *_ = _resume(folders[k] / "last.pt", configs[k], fingerprints[k], agent, *opts)
            results[k] = (agent, history)
    return results


class _StackedDataCache:
    """The device tensors of the shared arrays, built once, and a StackedData for any group of members."""

    def __init__(self, train_data, rewards, config, device):
        self.full = StackedData(train_data, rewards, config, resolve_device(device))
        self.rewards = list(rewards)

    def for_members(self, rewards) -> StackedData:
        group = copy.copy(self.full)
        rows = [next(i for i, r in enumerate(self.rewards) if r is reward) for reward in rewards]
        group.reward_rows = self.full.reward_rows[torch.as_tensor(rows, device=self.full.reward_rows.device)]
        return group


def _train_group(cache: _StackedDataCache, configs, rewards, validates, folders, fingerprints, n: int, until: int,
                 progress: bool, device, fused):
    """Train these members (all at the same epoch) together up to epoch ``until``; returns [(agent, history)]."""
    with flushed_denormals():
        return _train_group_epochs(cache, configs, rewards, validates, folders, fingerprints, n, until, progress,
                                   device, fused)


def _train_group_epochs(cache, configs, rewards, validates, folders, fingerprints, n, until, progress, device, fused):
    nets = EnsembleNetworks(configs, device, fused)
    data = cache.for_members(rewards)
    k_members, device = len(configs), nets.device
    histories = [_empty_history() for _ in configs]
    best = [(-math.inf, 0) for _ in configs]
    start_epoch = 0
    resumed = []
    for k, folder in enumerate(folders):
        if folder is None:
            continue
        last = folder / "last.pt"
        if last.exists():
            histories[k], start_epoch, best_score, best_epoch = _resume(last, configs[k], fingerprints[k],
                                                                        nets.agents[k], *nets._member_opts[k])
            best[k] = (best_score, best_epoch)
            resumed.append(k)
        write_run_config(folder, configs[k], n, fingerprints[k])
    if resumed:
        if len(resumed) != k_members:
            raise ValueError("members of one group must all resume or all start fresh")
        nets.load_members(resumed)

    batch_size = configs[0].batch_size
    steps_per_epoch = math.ceil(n / batch_size)
    bar = tqdm(total=steps_per_epoch * (until - start_epoch), desc=f"ddpg x{k_members}", unit="step",
               disable=not progress)
    for epoch in range(start_epoch + 1, until + 1):
        start = time.perf_counter()
        orders = torch.from_numpy(np.stack([epoch_order(c, n, epoch) for c in configs])).to(device)
        sums = torch.zeros(k_members, len(STAT_NAMES), dtype=torch.float64, device=device)
        for first in range(0, n, batch_size):
            stats = nets.update(data.batch(orders[:, first:first + batch_size]))
            sums += stats.double()                        # float64 sums of float32 statistics, as ddpg's floats
            bar.update(1)
        means = (sums / steps_per_epoch).tolist()
        train_seconds = time.perf_counter() - start
        for k in range(k_members):
            member_start = time.perf_counter()
            agent = nets.sync_member(k)
            score = float(validates[k](agent, epoch)) if validates[k] is not None else math.nan
            # A member's epoch time: its share of the batched steps plus its own validation.
            row = {"epoch": epoch, **dict(zip(STAT_NAMES, means[k], strict=True)), "validation": score,
                   "seconds": train_seconds / k_members + time.perf_counter() - member_start}
            for key in LOG_COLUMNS:
                histories[k][key].append(row[key])
            improved = validates[k] is None or score > best[k][0]      # strict: the earliest epoch wins a tie
            if improved:
                best[k] = (score if validates[k] is not None else -math.inf, epoch)
            if folders[k] is not None:
                write_epoch_files(folders[k], agent, *nets.optimizer_states(k), histories[k], epoch,
                                  best[k][0], best[k][1], fingerprints[k], improved)
        bar.set_postfix(epoch=epoch, critic=f"{np.mean([m[0] for m in means]):.4f}")
    bar.close()
    return [(nets.sync_member(k), histories[k]) for k in range(k_members)]
