"""K DDPG agents trained at once as one batched model: the same agents as ``singlib.ddpg_training.train_ddpg``, faster.

Why. A batch-32 step of one agent (3 x 512 networks) is too small to keep a CPU core busy: per-operation
overhead, the optimiser and the target update take a large share beside the matrix multiplies. Stacking the
weights of K agents into (K, in, out) tensors turns each layer of all K agents into ONE ``torch.baddbmm``, the K
optimiser steps into one fused Adam step over the stacked tensors, and the K target updates into one
``soft_update`` over them. Each agent keeps its own initial weights, its own data order and its own reward.

This module holds only the stacked networks and data: the arithmetic of a step is ``singlib.ddpg.ddpg_step``
(``critic_target``, ``critic_loss``, ``actor_loss`` with ``preactivation_penalty``, ``soft_update``) run on
(K, B, ...) tensors, and the epochs are ``singlib.ddpg_training.train_epochs``, the loop of the single-agent trainer.
For member k with config k:

* initial weights: those of ``DDPGAgent(config_k)`` (drawn under ``torch.manual_seed(config_k.seed)``),
  targets exact copies;
* data order: ``epoch_order(config_k, n, epoch)``, batches of ``batch_size`` in that order;
* after every epoch: its own ``validate(agent, epoch)``, best (earliest on ties) / last checkpoints, log.csv and
  config.json in its own folder, in the single trainer's file formats (``write_epoch_checkpoint``,
  ``commit_epoch``), so that either trainer resumes the other's run, and ``singlib.agents`` / evaluation read the
  agents unchanged.

The weights agree with K separate ``train_ddpg`` runs to float rounding, not bit for bit: a batched matrix
multiply adds its products in another order than ``addmm`` (tests/test_ensemble.py measures the difference), and
both trainers flush denormal floats to zero (``singlib.device.flushed_denormals``: much faster steps once Adam's
moments hold them, measured in docs/performance-history.md). A member's bits also depend on the group it trains
in (the batched multiply's blocking depends on K): the same members in the same groups, on the same device, torch
and thread count, give the same bits every time (``singlib.training.plan_work`` fixes the groups of a run).

All members must share one config except ``seed``, the heuristic they imitate (``imitation``, 'es' or 'les', if
any member imitates one, all must) and its weight ``imitation_weight`` (one learning rate, one batch size, one
schedule, one method: the stacked tensors take one optimiser step together), and one dataset except ``reward`` and
the heuristic's actions.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .compiled_step import CompiledStep, check_compilable
from .config import DDPGConfig, NetworkSizes
from .ddpg import IMITATION_KEY, Batch, DDPGAgent, critic_view, ddpg_step, to_tensors
from .ddpg_training import (
    Checkpoint,
    check_data,
    checkpoint_epochs,
    data_fingerprint,
    data_sizes,
    empty_history,
    read_checkpoint,
    settle_checkpoints,
    train_epochs,
)
from .device import resolve_device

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

    def mlp(self, x: torch.Tensor) -> torch.Tensor:
        """(K, B, sizes[0]) -> (K, B, sizes[-1]), every member's MLP on its own rows."""
        layers = self.layers()
        for i, (weight, bias) in enumerate(layers):
            x = torch.baddbmm(bias.unsqueeze(1), x, weight)
            if i < len(layers) - 1:
                x = torch.relu(x)
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x)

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


class StackedActor(StackedMLP):
    """K actors: (K, B, actor_dim) -> (K, B, action_dim) in (-1, 1); ``preactivation`` before the tanh
    (the interface of ``singlib.ddpg.Actor``, with a member axis)."""

    def preactivation(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp(obs)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.mlp(obs))


class StackedCritic(StackedMLP):
    """K critics: state (K, B, critic_state_dim) and action (K, B, action_dim) -> (K, B)
    (the interface of ``singlib.ddpg.Critic``, with a member axis)."""

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        # squeeze to (K, B): a (K, B, 1) Q against a (K, B) target would broadcast in the loss
        return self.mlp(torch.cat([state, action], -1)).squeeze(-1)


def _member_view(stacked: torch.Tensor, k: int) -> torch.Tensor:
    """Member k of a stacked parameter (or of its optimiser state) in the shape of the single agent's tensor:
    (K, in, out) -> (out, in) (a transposed view), (K, out) -> (out,)."""
    return stacked[k].T if stacked.dim() == 3 else stacked[k]


NETWORK_NAMES = ("actor", "critic", "actor_target", "critic_target")
"""The four networks of an agent, as ``DDPGAgent.networks`` and the checkpoint files name them."""


class EnsembleNetworks:
    """The stacked actor, critic and their targets of K members, and their two Adam optimisers.

    configs: one DDPGConfig per member, equal except ``seed``; sizes: the data's widths (``data_sizes``). Member k
    starts from ``DDPGAgent(configs[k], sizes)``.
    ``agents[k]`` is a single-agent ``DDPGAgent`` of member k on the CPU, kept for files and validation:
    ``sync_member(k)`` copies the stacked weights into it. ``update(batch)`` is ``ddpg.ddpg_step`` on them, or with
    ``compile_step`` the same step compiled (``singlib.compiled_step.CompiledStep``).
    """

    def __init__(self, configs: Sequence[DDPGConfig], sizes: NetworkSizes, device="cpu", fused: bool | None = None,
                 compile_step: bool = False):
        self.configs = list(configs)
        if not self.configs:
            raise ValueError("an ensemble needs at least one member")
        check_compatible(self.configs)
        c = self.configs[0]
        self.config, self.members, self.device = c, len(self.configs), resolve_device(device)
        self.sizes = NetworkSizes(*sizes)
        sizes = self.sizes
        self.actor = StackedActor([sizes.actor_dim, *c.hidden, sizes.action_dim], self.members)
        self.critic = StackedCritic([sizes.critic_state_dim(c) + sizes.action_dim, *c.hidden, 1], self.members)
        self.agents = [DDPGAgent(config, sizes) for config in self.configs]   # the single trainer's initial weights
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
        self.imitation_weights = torch.tensor([config.imitation_weight for config in self.configs],
                                              dtype=torch.float32, device=self.device)
        """(K,) lambda of every member (DDPG+BC); zeros without imitation."""
        self._loaded_steps: dict[int, tuple] = {}
        """member -> (actor, critic) Adam step of the checkpoint it was loaded from (``load_member``)."""
        self.compiled = (CompiledStep(self, self.actor_opt, self.critic_opt, c, stacked=True)
                         if compile_step else None)

    def update(self, batch: Batch) -> torch.Tensor:
        """One DDPG step of every member, each on its own rows: ``ddpg.ddpg_step`` on the stacked networks, with
        each member's own imitation weight.

        batch: stacked Batch, actor_obs (K, B, actor_dim), full_state (K, B, critic state), action (K, B, 2),
        reward (K, B), done (K, B), next_* like the current ones, heuristic_action (K, B, 2) or None. Returns (K, 6)
        statistics (no gradient), columns ``ddpg.STAT_NAMES``, each what ``ddpg.update`` returns for that member.
        """
        if self.compiled is not None:
            return self.compiled(batch, self.imitation_weights)
        return ddpg_step(self, self.actor_opt, self.critic_opt, batch, self.config, self.imitation_weights)

    # --- members <-> single agents -----------------------------------------------------------
    def _stacks(self):
        return {name: getattr(self, name) for name in NETWORK_NAMES}

    def sync_member(self, k: int) -> DDPGAgent:
        """Copy member k's stacked weights into ``agents[k]`` (CPU) and return it."""
        agent = self.agents[k]
        for name, stacked in self._stacks().items():
            stacked.get_member(k, getattr(agent, name).net)
        return agent

    def optimizer_states(self, k: int) -> tuple[dict, dict]:
        """Member k's (actor, critic) Adam state dicts, exactly as the single trainer's optimisers would hold them:
        the same hyperparameters (param_groups) and per-tensor states in the single agent's shapes."""
        states = []
        for stacked_opt in (self.actor_opt, self.critic_opt):
            saved = stacked_opt.state_dict()
            state = {}
            for i, p in enumerate(stacked_opt.param_groups[0]["params"]):
                if p in stacked_opt.state:
                    s = stacked_opt.state[p]
                    state[i] = {"step": s["step"].detach().to("cpu", copy=True),
                                "exp_avg": _member_view(s["exp_avg"], k).to("cpu", copy=True).contiguous(),
                                "exp_avg_sq": _member_view(s["exp_avg_sq"], k).to("cpu", copy=True).contiguous()}
            states.append({"state": state, "param_groups": saved["param_groups"]})
        return states[0], states[1]

    def load_member(self, k: int, checkpoint: Checkpoint) -> None:
        """Member k's networks and Adam states from its single-trainer checkpoint (``ddpg_training.read_checkpoint``).

        The stacked optimisers hold one step count for all members: every member loaded must be at the same step
        (ValueError otherwise), which the members of one group, all at one epoch, are."""
        self.agents[k].load_state_dict(checkpoint.networks)
        for name, stacked in self._stacks().items():
            stacked.set_member(k, getattr(self.agents[k], name).net)
        steps = []
        for stacked_opt, member in ((self.actor_opt, checkpoint.actor_optimizer),
                                    (self.critic_opt, checkpoint.critic_optimizer)):
            member_state = member["state"]
            steps.append(float(member_state[0]["step"]) if member_state else None)
            for i, p in enumerate(stacked_opt.param_groups[0]["params"] if member_state else ()):
                state = stacked_opt.state[p]
                if not state:                   # the first member loaded: the stacked buffers, zero for the others
                    state["step"] = member_state[i]["step"].detach().clone().to(p.device)
                    state["exp_avg"] = torch.zeros_like(p, memory_format=torch.contiguous_format)
                    state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.contiguous_format)
                for key in ("exp_avg", "exp_avg_sq"):
                    _member_view(state[key], k).copy_(member_state[i][key])
        self._loaded_steps[k] = tuple(steps)
        if len(set(self._loaded_steps.values())) > 1:
            raise ValueError(f"cannot stack the optimisers: the members are at different steps "
                             f"{sorted(set(self._loaded_steps.values()), key=str)}")


def _shared_part(config: DDPGConfig) -> DDPGConfig:
    """The config with what members may differ in set to one value: the seed, the heuristic imitated (if any) and
    its weight."""
    imitates = config.imitation != "none"
    return replace(config, seed=0, imitation="es" if imitates else "none", imitation_weight=1.0 if imitates else 0.0)


def check_compatible(configs: Sequence[DDPGConfig]) -> None:
    """ValueError unless the configs are equal apart from ``seed``, ``imitation`` ('es' vs 'les') and
    ``imitation_weight`` (what one stacked optimiser step needs)."""
    first = _shared_part(configs[0])
    for config in configs[1:]:
        if _shared_part(config) != first:
            diff = sorted(k for k, v in _shared_part(config).to_dict().items() if first.to_dict()[k] != v)
            raise ValueError(f"ensemble members must share one config except 'seed', the heuristic imitated and "
                             f"its weight; fields {diff} differ")


# ------------------------------------------------------------------------------------------------
# Data
# ------------------------------------------------------------------------------------------------

def _table(arrays: Sequence[np.ndarray], device) -> tuple[torch.Tensor, torch.Tensor]:
    """(table, rows): the distinct arrays stacked, float32 (U, N, ...), and for every entry of ``arrays`` the row
    of the table that holds it, (len(arrays),) long: members with the same reward (or heuristic) share a row."""
    unique, rows = [], []
    for array in arrays:
        found = next((i for i, u in enumerate(unique) if u is array or np.array_equal(u, array)), None)
        if found is None:
            unique.append(array)
            found = len(unique) - 1
        rows.append(found)
    table = torch.as_tensor(np.stack([np.asarray(u, np.float32) for u in unique])).to(device)
    return table, torch.as_tensor(rows, dtype=torch.long, device=device)


class StackedData:
    """The shared training arrays on the device, and each member's reward row (and heuristic-action row).

    data: the dict ``train_ddpg`` takes (DATA_KEYS); rewards: one (N,) reward array per member; heuristic_actions:
    None, or one (N, 2) array per member of the heuristic it imitates (members of one ensemble all imitate one, or
    none does). ``batch(idx)`` gathers a stacked Batch for (K, B) row indices.
    """

    def __init__(self, data: dict, rewards: Sequence[np.ndarray], config: DDPGConfig, device,
                 heuristic_actions: Sequence[np.ndarray] | None = None):
        self.tensors = to_tensors(critic_view({k: v for k, v in data.items() if k != IMITATION_KEY}, config), device)
        self.reward_table, self.reward_rows = _table(list(rewards), device)
        self.imitation_table = self.imitation_rows = None
        if heuristic_actions is not None:
            if len(heuristic_actions) != len(rewards):
                raise ValueError(f"{len(heuristic_actions)} heuristic-action arrays for {len(rewards)} members")
            self.imitation_table, self.imitation_rows = _table(list(heuristic_actions), device)

    def for_members(self, members: Sequence[int]) -> StackedData:
        """The same device tensors (no copy) for a group of this data's members (their indices)."""
        group = copy.copy(self)
        chosen = torch.as_tensor(list(members), dtype=torch.long, device=self.reward_rows.device)
        group.reward_rows = self.reward_rows[chosen]
        if self.imitation_rows is not None:
            group.imitation_rows = self.imitation_rows[chosen]
        return group

    def batch(self, idx: torch.Tensor) -> Batch:
        k, b = idx.shape
        flat = idx.reshape(-1)
        t = self.tensors

        def rows(x):
            return x.index_select(0, flat).view(k, b, *x.shape[1:])

        reward = self.reward_table[self.reward_rows.unsqueeze(1), idx]
        heuristic_action = (None if self.imitation_table is None
                            else self.imitation_table[self.imitation_rows.unsqueeze(1), idx])
        return Batch(rows(t.actor_obs), rows(t.full_state), rows(t.action), reward, rows(t.done),
                     rows(t.next_actor_obs), rows(t.next_full_state), heuristic_action)


class EnsembleLearner:
    """K stacked members as ``ddpg_training.train_epochs`` trains them (the interface of
    ``ddpg_training.AgentLearner``)."""

    def __init__(self, nets: EnsembleNetworks, data: StackedData):
        self.nets, self.data = nets, data
        self.members, self.device, self.sizes = nets.members, nets.device, nets.sizes

    def step(self, idx: torch.Tensor) -> torch.Tensor:
        """One step of every member on its rows idx (K, B) -> statistics (K, 6)."""
        return self.nets.update(self.data.batch(idx))

    def member(self, k: int) -> DDPGAgent:
        """Member k as a single-agent DDPGAgent on the CPU (its weights copied out of the stack)."""
        return self.nets.sync_member(k)

    def optimizer_states(self, k: int) -> tuple[dict, dict]:
        return self.nets.optimizer_states(k)

    def load_member(self, k: int, checkpoint: Checkpoint) -> None:
        self.nets.load_member(k, checkpoint)


# ------------------------------------------------------------------------------------------------
# Training
# ------------------------------------------------------------------------------------------------

def train_ensemble(train_data: dict, configs: Sequence[DDPGConfig], *, rewards: Sequence[np.ndarray] | None = None,
                   validates: Sequence[Callable[[DDPGAgent, int], float] | None] | None = None,
                   checkpoint_dirs: Sequence | None = None, progress: bool = True, device="cpu",
                   fused: bool | None = None, until: Sequence[int] | None = None,
                   heuristic_actions: Sequence[np.ndarray] | None = None, compile_step: bool = False):
    """Train K agents together; member k is what ``train_ddpg(data_k, configs[k], validate=validates[k],
    checkpoint_dir=checkpoint_dirs[k])`` trains, with data_k = train_data with ``reward`` = rewards[k] (and
    ``heuristic_action`` = heuristic_actions[k]).

    train_data: the arrays ``train_ddpg`` takes (N rows, DATA_KEYS), shared by every member; rewards: optional
    per-member (N,) rewards (default: train_data['reward'] for all); heuristic_actions: for members that imitate a
    heuristic, per-member (N, 2) actions of theirs (default: train_data['heuristic_action'] for all, if it holds
    one). configs: equal except ``seed``, ``imitation`` and ``imitation_weight`` (``check_compatible``).
    validates, checkpoint_dirs: optional, one per member (None entries allowed). Each folder gets the single
    trainer's files after every epoch and resumes from its last.pt; an epoch is committed for the whole group at
    once (``settle_checkpoints``), so a run stopped between two members' files resumes them from one epoch, bit
    for bit as an uninterrupted run. If the members' folders hold different epochs all the same (agents trained
    apart, brought together), the members behind train first, among themselves, up to the others, then all
    continue together (the weights then differ slightly from a run that trained them together throughout).
    until: optional, per member, the epoch to stop at (default
    ``configs[k].epochs``; a later call with the full schedule continues from there).
    device: 'cpu', 'cuda' or 'auto'. fused: fused Adam (default True). compile_step: the step compiled
    (``singlib.compiled_step``, ``--compile``; ValueError before any work where inductor cannot compile here).

    Returns [(agent, history)] per member, as ``train_ddpg`` returns them.
    """
    configs = list(configs)
    k_members = len(configs)
    if k_members == 0:
        raise ValueError("train_ensemble needs at least one config")
    check_compatible(configs)
    if compile_step:
        check_compilable(device)
    rewards = list(rewards) if rewards is not None else [train_data["reward"]] * k_members
    validates = list(validates) if validates is not None else [None] * k_members
    folders = [Path(d) if d is not None else None for d in (checkpoint_dirs or [None] * k_members)]
    until = [int(u) for u in until] if until is not None else [c.epochs for c in configs]
    for name, values in (("rewards", rewards), ("validates", validates), ("checkpoint_dirs", folders),
                         ("until", until)):
        if len(values) != k_members:
            raise ValueError(f"{name} has {len(values)} entries for {k_members} members")
    if any(not 1 <= u <= c.epochs for u, c in zip(until, configs, strict=True)):
        raise ValueError(f"until must lie in 1..epochs for every member, got {until}")
    imitates = configs[0].imitation != "none"
    if imitates and heuristic_actions is None:
        heuristic_actions = [train_data.get(IMITATION_KEY)] * k_members
    if not imitates:
        heuristic_actions = None
    elif len(heuristic_actions) != k_members:
        raise ValueError(f"heuristic_actions has {len(heuristic_actions)} entries for {k_members} members")
    shared = {key: value for key, value in train_data.items() if key != IMITATION_KEY}
    member_data = [{**shared, "reward": reward, **({IMITATION_KEY: heuristic_actions[k]} if imitates else {})}
                   for k, reward in enumerate(rewards)]
    n = 0
    for data in member_data:
        n = check_data(data, configs[0])
    sizes = data_sizes(train_data)
    fingerprints = [data_fingerprint(data) if folder is not None else None
                    for data, folder in zip(member_data, folders, strict=True)]
    stacked_data = None
    if any(folder is None for folder in folders) and any(checkpoint_epochs(folder) for folder in folders):
        raise ValueError("members without a checkpoint folder cannot train beside members that resume theirs")

    settle_checkpoints(folders)
    results: list = [None] * k_members
    while True:
        finished = [checkpoint_epochs(folder) for folder in folders]          # epochs in each member's last.pt
        behind = [k for k in range(k_members) if finished[k] < until[k] and results[k] is None]
        if not behind:
            break
        low = min(finished[k] for k in behind)
        group = [k for k in behind if finished[k] == low]
        ahead = [finished[k] for k in behind if finished[k] > low]
        stop = min([*ahead, *(until[k] for k in group)])
        if stacked_data is None:
            stacked_data = StackedData(shared, rewards, configs[0], resolve_device(device), heuristic_actions)
        nets = EnsembleNetworks([configs[k] for k in group], sizes, device, fused, compile_step)
        learner = EnsembleLearner(nets, stacked_data.for_members(group))
        histories = train_epochs(learner, [configs[k] for k in group], n, stop,
                                 validates=[validates[k] for k in group], folders=[folders[k] for k in group],
                                 fingerprints=[fingerprints[k] for k in group], progress=progress,
                                 desc=f"ddpg x{len(group)}")
        for i, k in enumerate(group):
            if stop == until[k]:                          # else: the next round reads the folders again
                results[k] = (nets.sync_member(i), histories[i])
    for k in range(k_members):
        if results[k] is None:                            # finished before this call: read it back like train_ddpg
            agent, history = DDPGAgent(configs[k], sizes), empty_history()
            if folders[k] is not None and (folders[k] / "last.pt").exists():
                checkpoint = read_checkpoint(folders[k] / "last.pt", configs[k], sizes, fingerprints[k])
                agent.load_state_dict(checkpoint.networks)
                history = checkpoint.history
            results[k] = (agent, history)
    return results
