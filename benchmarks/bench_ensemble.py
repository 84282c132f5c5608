"""What the batched trainer and the autoencoder's threads buy: ms per agent-step, AE epoch, side by side.

    OMP_NUM_THREADS=1 python benchmarks/bench_ensemble.py [--repeats 3] [--steps 120] [--ks 1 3 9] [--skip-ae]
        [--skip-compiled]

* DDPG at the paper's sizes (batch 32; actor 260 -> 512 -> 512 -> 512 -> 2, critic 146 -> 512 -> 512 -> 512 -> 1),
  one torch thread, each variant with its batch gather:
  - ``single agent``: the single-agent trainer's step (``ddpg_training.AgentLearner``: ``ddpg_step`` on nn.Linear
    layers);
  - ``K=k``: the batched trainer's step (``ensemble.EnsembleLearner``: ``ddpg_step`` on stacked networks);
  - ``K=k before``: the batched step as the trainer had it before the update was written once (its own copy of
    the arithmetic, kept here for the side-by-side comparison: the same operations, so the same cost is expected);
  - ``K=k targets early``: the same step with each target update moved right after its network's Adam step (while
    the freshly written weights may still be in cache; the same numbers, bit for bit, since the two are
    independent);
  - ``K=k matmuls``: only the step's matrix multiplies (every ``bmm`` of the forward and backward passes, of the
    same shapes, on preallocated tensors): the floor the rest of the step adds to;
  - ``single agent compiled``, ``K=k compiled``: the same trainers' step compiled (``--compile``,
    ``singlib.compiled_step``: the update written out by hand, compiled by torch.compile, fed to the same fused
    Adam), compiled during the warm-up (not timed); printed beside its ratio to the step it replaces and to the
    matmul floor (left out with ``--skip-compiled`` or where inductor cannot compile).
  Each variant runs about ``--steps`` agent-steps per repeat, the variants interleaved within every repeat so that
  the machine's load hits them alike; the best repeat counts (CPU time of this process). Printed: ms per step, ms
  per agent-step, the ratio to the matmul floor of the same K, and the projection to 50 epochs of 100 000
  transitions for 9 agents on 1 and 2 cores.
* The equivalence at these sizes: the largest weight difference between K = 3 members and 3 single agents after
  1 and ``--steps`` steps, and between K = 3 members stepped by the compiled step and by ``ddpg_step``, beside what
  one ulp of difference in the critic's weights grows to.
* The autoencoder: one epoch of ``--ae-images`` synthetic scenes through ``train_autoencoder`` at 1 and 2
  threads, with and without fused Adam, projected to the reproduction's 21 535 training images.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_learning import synthetic_codes, synthetic_transitions

from singlib.autoencoder import AutoencoderConfig, train_autoencoder
from singlib.compiled_step import compile_problem
from singlib.ddpg import (
    DDPGConfig,
    actor_loss,
    critic_loss,
    critic_target,
    preactivation_magnitude,
    preactivation_penalty,
    soft_update,
)
from singlib.ddpg_training import AgentLearner, epoch_order
from singlib.device import flushed_denormals
from singlib.ensemble import EnsembleLearner, EnsembleNetworks, StackedData
from singlib.config import DEFAULT_SIZES

DATASET = 100_000
"""Transitions the projections are made for."""
AGENTS = 9
"""3 rewards x 3 seeds."""
AE_TRAIN_IMAGES = 21_535
"""Training images of the reproduction's autoencoder (24 000 states, 10 % held out by episode)."""


def update_before(nets: EnsembleNetworks, batch) -> torch.Tensor:
    """The batched step as ``EnsembleNetworks.update`` computed it before ``ddpg_step`` existed (a verbatim copy of
    its arithmetic, for the side-by-side timing only)."""
    c = nets.config
    with torch.no_grad():
        next_action = torch.tanh(nets.actor_target.mlp(batch.next_actor_obs))
        next_q = nets.critic_target.mlp(torch.cat([batch.next_full_state, next_action], -1)).squeeze(-1)
        y = batch.reward + c.gamma * (1.0 - batch.done) * next_q
    q = nets.critic.mlp(torch.cat([batch.full_state, batch.action], -1)).squeeze(-1)
    critic_losses = (q - y).pow(2).mean(1)
    nets.critic_opt.zero_grad(set_to_none=True)
    critic_losses.sum().backward()
    nets.critic_opt.step()
    preact = nets.actor.mlp(batch.actor_obs)
    magnitude = preact.abs().mean((1, 2))
    penalty = c.preactivation_weight * torch.relu(magnitude - c.preactivation_threshold) ** 2
    actor_q = nets.critic.mlp(torch.cat([batch.full_state, torch.tanh(preact)], -1)).squeeze(-1)
    actor_losses = -actor_q.mean(1) + penalty
    nets.actor_opt.zero_grad(set_to_none=True)
    actor_losses.sum().backward(inputs=list(nets.actor.parameters()))
    nets.actor_opt.step()
    # Its target update was one call of torch's private _foreach_lerp_; singlib's soft_update gives the same bits
    # (tests/test_ddpg.py) through the public Tensor.lerp_.
    soft_update([*nets.actor_target.parameters(), *nets.critic_target.parameters()],
                [*nets.actor.parameters(), *nets.critic.parameters()], c.polyak, c.polyak_convention)
    return torch.stack([critic_losses, actor_losses, q.mean(1), penalty, magnitude], 1).detach()


def update_targets_early(nets: EnsembleNetworks, batch) -> torch.Tensor:
    """``ddpg_step`` with each soft update right after its network's Adam step (the same functions, reordered)."""
    c = nets.config
    y = critic_target(batch.reward, batch.done, batch.next_actor_obs, batch.next_full_state, nets.actor_target,
                      nets.critic_target, c.gamma)
    q = nets.critic(batch.full_state, batch.action)
    critic_losses = critic_loss(q, y)
    nets.critic_opt.zero_grad(set_to_none=True)
    critic_losses.sum().backward()
    nets.critic_opt.step()
    soft_update(nets.critic_target, nets.critic, c.polyak, c.polyak_convention)
    preact = nets.actor.preactivation(batch.actor_obs)
    actor_losses = actor_loss(nets.critic(batch.full_state, torch.tanh(preact)), preact, c.preactivation_weight,
                              c.preactivation_threshold)
    nets.actor_opt.zero_grad(set_to_none=True)
    actor_losses.sum().backward(inputs=list(nets.actor.parameters()))
    nets.actor_opt.step()
    soft_update(nets.actor_target, nets.actor, c.polyak, c.polyak_convention)
    with torch.no_grad():
        return torch.stack([critic_losses, actor_losses, q.mean(-1), preactivation_penalty(
            preact, c.preactivation_weight, c.preactivation_threshold), preactivation_magnitude(preact)], -1)


class Runner:
    """A trainer's inner loop over one epoch's order, restarted at its end: gather a batch, one step."""

    def __init__(self, learner, configs, n: int, step=None):
        self.learner, self.step_of = learner, step
        self.orders = torch.from_numpy(np.stack([epoch_order(c, n, 1) for c in configs]))
        self.batch_size, self.position = configs[0].batch_size, 0

    def step(self):
        if self.position + self.batch_size > self.orders.shape[1]:
            self.position = 0
        idx = self.orders[:, self.position:self.position + self.batch_size]
        self.position += self.batch_size
        if self.step_of is None:
            self.learner.step(idx)
        else:
            self.step_of(self.learner.nets, self.learner.data.batch(idx))


class MatmulRunner:
    """Only the matrix multiplies of one batched DDPG step of K members, on preallocated tensors."""

    def __init__(self, config: DDPGConfig, members: int):
        b = config.batch_size
        actor = [DEFAULT_SIZES.actor_dim, *config.hidden, DEFAULT_SIZES.action_dim]
        critic = [DEFAULT_SIZES.critic_state_dim(config) + DEFAULT_SIZES.action_dim, *config.hidden, 1]

        def forward(sizes):
            return [(b, i, o) for i, o in itertools.pairwise(sizes)]

        def weight_grads(sizes):
            return [(i, b, o) for _, i, o in forward(sizes)]

        def input_grads(sizes, first: bool):
            return [(b, o, i) for _, i, o in forward(sizes)[0 if first else 1:]]

        shapes = (forward(actor) + forward(critic)                                     # targets
                  + forward(critic) + weight_grads(critic) + input_grads(critic, False)  # critic step
                  + forward(actor) + forward(critic) + input_grads(critic, True)         # actor step: dQ/da
                  + weight_grads(actor) + input_grads(actor, False))
        self.pairs = [(torch.randn(members, m, k), torch.randn(members, k, n), torch.empty(members, m, n))
                      for m, k, n in shapes]
        self.flops = 2 * sum(m * k * n for m, k, n in shapes)
        """Floating-point operations of one member's step."""

    def step(self):
        for a, b, out in self.pairs:
            torch.bmm(a, b, out=out)


def runners_for(config: DDPGConfig, data: dict, ks, compiled: bool = False) -> dict:
    n = len(data["reward"])
    out = {"single agent": (Runner(AgentLearner(config, data), [config], n), 1)}
    if compiled:
        out["single agent compiled"] = (Runner(AgentLearner(config, data, compile_step=True), [config], n), 1)
    for k in ks:
        configs = [replace(config, seed=s) for s in range(k)]
        rewards = member_rewards(data, k)

        for suffix, step in (("", None), (" before", update_before), (" targets early", update_targets_early)):
            learner = EnsembleLearner(EnsembleNetworks(configs, DEFAULT_SIZES),
                                      StackedData(data, rewards, config, "cpu"))
            out[f"K={k}{suffix}"] = (Runner(learner, configs, n, step), k)
        if compiled:
            learner = EnsembleLearner(EnsembleNetworks(configs, DEFAULT_SIZES, compile_step=True),
                                      StackedData(data, rewards, config, "cpu"))
            out[f"K={k} compiled"] = (Runner(learner, configs, n), k)
        out[f"K={k} matmuls"] = (MatmulRunner(config, k), k)
    return out


def member_rewards(data: dict, k: int) -> list:
    """Three rewards (as sparse / es / les), cycled over the members."""
    rng = np.random.default_rng(1)
    rewards = [data["reward"], *(rng.normal(size=len(data["reward"])).astype(np.float32) for _ in range(2))]
    return [rewards[i % 3] for i in range(k)]


def bench_ddpg(steps: int, repeats: int, ks, compiled: bool = False) -> dict:
    """{variant: (CPU ms a step, K)}, the best of ``repeats`` interleaved windows of about ``steps`` agent-steps."""
    config = DDPGConfig(batch_size=32)
    data = synthetic_transitions(32 * 200, DEFAULT_SIZES.actor_dim)
    runners = runners_for(config, data, ks, compiled)
    with flushed_denormals():                         # as both trainers run
        for runner, _ in runners.values():            # warm-up
            for _ in range(10):
                runner.step()
        cpu = dict.fromkeys(runners, math.inf)
        for _ in range(repeats):
            for name, (runner, k) in runners.items():
                count = max(5, steps // k)            # about the same time per variant: the best window is as likely
                start_cpu = time.process_time()
                for _ in range(count):
                    runner.step()
                cpu[name] = min(cpu[name], (time.process_time() - start_cpu) / count * 1000)
    return {name: (cpu[name], k) for name, (_, k) in runners.items()}


def weight_difference(a, b) -> float:
    return max((x - y).abs().max().item() for name, net in a.state_dict().items()
               for x, y in zip(net.values(), b.state_dict()[name].values(), strict=True))


def equivalence(steps: int) -> tuple[float, float]:
    """Largest |weight difference| between 3 stacked members and 3 single agents after 1 and ``steps`` steps."""
    config = DDPGConfig(batch_size=32)
    data = synthetic_transitions(32 * steps, DEFAULT_SIZES.actor_dim)
    configs = [replace(config, seed=s) for s in range(3)]
    rewards = member_rewards(data, 3)
    n = len(data["reward"])
    stacked = StackedData(data, rewards, config, "cpu")
    ensemble = Runner(EnsembleLearner(EnsembleNetworks(configs, DEFAULT_SIZES), stacked), configs, n)
    singles = [Runner(AgentLearner(c, {**data, "reward": r}), [c], n) for c, r in zip(configs, rewards, strict=True)]
    after = []
    for step in range(steps):
        ensemble.step()
        for single in singles:
            single.step()
        if step in (0, steps - 1):
            after.append(max(weight_difference(ensemble.learner.member(k), single.learner.member(0))
                             for k, single in enumerate(singles)))
    return after[0], after[-1]


def compiled_equivalence(steps: int) -> tuple[float, float]:
    """Largest |weight difference| between 3 stacked members stepped by the compiled step and by ``ddpg_step``,
    after 1 and ``steps`` steps."""
    config = DDPGConfig(batch_size=32)
    data = synthetic_transitions(32 * steps, DEFAULT_SIZES.actor_dim)
    configs = [replace(config, seed=s) for s in range(3)]
    rewards = member_rewards(data, 3)
    n = len(data["reward"])
    eager, compiled = (Runner(EnsembleLearner(EnsembleNetworks(configs, DEFAULT_SIZES, compile_step=flag),
                                              StackedData(data, rewards, config, "cpu")), configs, n)
                       for flag in (False, True))
    after = []
    for step in range(steps):
        eager.step()
        compiled.step()
        if step in (0, steps - 1):
            after.append(max(weight_difference(eager.learner.member(k), compiled.learner.member(k))
                             for k in range(3)))
    return after[0], after[-1]


def rounding_reference(steps: int) -> tuple[float, float]:
    """The same largest difference between a single agent and itself with every critic weight moved by one ulp
    (the next float32): how far float rounding alone carries two runs apart, for comparison with ``equivalence``."""
    config = DDPGConfig(batch_size=32)
    data = synthetic_transitions(32 * steps, DEFAULT_SIZES.actor_dim)
    n = len(data["reward"])
    a, b = Runner(AgentLearner(config, data), [config], n), Runner(AgentLearner(config, data), [config], n)
    with torch.no_grad():
        for p in b.learner.agent.critic.parameters():
            p.copy_(torch.nextafter(p, torch.full_like(p, math.inf)))
    after = []
    for step in range(steps):
        a.step()
        b.step()
        if step in (0, steps - 1):
            after.append(weight_difference(a.learner.agent, b.learner.agent))
    return after[0], after[-1]


def bench_autoencoder(n_images: int, repeats: int) -> dict:
    codes = synthetic_codes(n_images + 8)
    config = AutoencoderConfig(epochs=1)
    variants = {(threads, fused): math.inf for threads in (1, 2) for fused in (False, True)}
    train_autoencoder(codes[:32], codes[-8:], config, progress=False)            # warm-up
    for _ in range(repeats):
        for threads, fused in variants:
            start = time.perf_counter()
            train_autoencoder(codes[:n_images], codes[-8:], config, progress=False, threads=threads, fused=fused)
            variants[threads, fused] = min(variants[threads, fused], time.perf_counter() - start)
    return variants


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--ks", type=int, nargs="+", default=[1, 3, 9], help="ensemble sizes to time")
    parser.add_argument("--ae-images", type=int, default=256)
    parser.add_argument("--skip-ae", action="store_true")
    parser.add_argument("--skip-equivalence", action="store_true")
    parser.add_argument("--skip-compiled", action="store_true", help="leave out the compiled step (--compile)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {os.cpu_count()} cores, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"best of {args.repeats} x ~{args.steps} agent-steps, variants interleaved, CPU time of this process")

    problem = None if args.skip_compiled else compile_problem()
    compiled = not args.skip_compiled and problem is None
    if problem is not None:
        print(f"the compiled step is left out: inductor cannot compile here ({problem})")
    print("\n== DDPG, batch 32, 3 x 512 (actor 260 -> 2, critic 146 -> 1), one thread ==")
    figures = bench_ddpg(args.steps, args.repeats, args.ks, compiled)
    steps = 50 * math.ceil(DATASET / 32)
    flops = MatmulRunner(DDPGConfig(batch_size=32), 1).flops
    for name, (ms, k) in figures.items():
        per_agent = ms / k
        floor = (figures.get(f"K={k} matmuls", (math.nan, k))[0] / k if not name.startswith("single agent")
                 else math.nan)
        minutes = AGENTS * steps * per_agent / 1000 / 60
        extra = (f", {flops / per_agent / 1e6:5.1f} GFLOP/s" if name.endswith("matmuls")
                 else f", {per_agent / floor:4.2f} x its matmuls" if not math.isnan(floor) else "")
        print(f"{name:20s}: {ms:7.2f} ms a step, {per_agent:6.2f} ms an agent-step{extra} -> {AGENTS} agents x 50 "
              f"epochs: {minutes:6.1f} min on 1 core, {minutes / 2:6.1f} on 2")
    for k in args.ks:
        now, before, early = (figures[f"K={k}{suffix}"][0] for suffix in ("", " before", " targets early"))
        print(f"K={k}: ddpg_step / the step before: {now / before:4.2f}; targets early / ddpg_step: {early / now:4.2f}")
    if compiled:
        single, single_compiled = figures["single agent"][0], figures["single agent compiled"][0]
        print(f"single agent: compiled {single_compiled:6.2f} ms an agent-step, {single_compiled / single:4.2f} x "
              f"its ddpg_step ({single:6.2f})")
        for k in args.ks:
            now, fast, floor = (figures[f"K={k}{suffix}"][0] / k for suffix in ("", " compiled", " matmuls"))
            print(f"K={k}: compiled {fast:6.2f} ms an agent-step, {fast / now:4.2f} x its ddpg_step ({now:6.2f}), "
                  f"{fast / floor:4.2f} x its matmuls ({floor:6.2f}; ddpg_step {now / floor:4.2f} x)")
    if not args.skip_equivalence:
        one, many = equivalence(args.steps)
        print(f"equivalence, 3 members vs 3 single agents: max |weight difference| {one:.2e} after 1 step, "
              f"{many:.2e} after {args.steps}")
        if compiled:
            one, many = compiled_equivalence(args.steps)
            print(f"equivalence, 3 members compiled vs ddpg_step: max |weight difference| {one:.2e} after 1 step, "
                  f"{many:.2e} after {args.steps}")
        one, many = rounding_reference(args.steps)
        print(f"reference, a single agent vs itself with its critic weights one ulp apart: {one:.2e} after 1 step, "
              f"{many:.2e} after {args.steps} (Adam's normalised steps carry rounding differences far)")

    if not args.skip_ae:
        print(f"\n== autoencoder, one epoch of {args.ae_images} images (batch 32) ==")
        variants = bench_autoencoder(args.ae_images, args.repeats)
        base = variants[1, False]
        for (threads, fused), seconds in variants.items():
            print(f"{threads} thread(s), {'fused' if fused else 'for-loop'} Adam: {seconds:6.2f} s "
                  f"({args.ae_images / seconds:5.1f} images/s, {base / seconds:4.2f} x 1 thread for-loop) -> "
                  f"an epoch of {AE_TRAIN_IMAGES:,} images: {AE_TRAIN_IMAGES / args.ae_images * seconds / 60:5.1f} min")


if __name__ == "__main__":
    main()
