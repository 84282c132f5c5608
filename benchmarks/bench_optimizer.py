"""The optimiser and the target update alone, three ways: ms per agent-step at K = 1, 5, 9, side by side.

    OMP_NUM_THREADS=1 python benchmarks/bench_optimizer.py [--ks 1 5 9] [--repeats 5]

One Adam step (torch's fused CPU kernel, ``torch._fused_adam_``, as ``torch.optim.Adam(fused=True)`` runs it)
and one soft update (``singlib.ddpg.soft_update``, the trainer's) of the critic and the actor of K stacked agents
at the paper's sizes, on random gradients, with flushed denormals, in three orders:

* ``stacked``: one fused Adam call over the stacked (K, in, out) tensors, then one soft update over them (what the
  trainer runs);
* ``member-chunked``: per member, one fused Adam call over its views, then its soft update, while its weights may
  still be in cache;
* ``tensor-interleaved``: per stacked tensor, its Adam step, then its target's soft update.

A large buffer is written between two measured steps, as a DDPG step's matrix multiplies would evict the caches.
The variants are interleaved within every repeat; the best repeat counts (CPU time of this process).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch

from singlib.config import DEFAULT_SIZES
from singlib.ddpg import DDPGConfig, soft_update
from singlib.device import flushed_denormals

ADAM = {"lr": 1e-3, "beta1": 0.9, "beta2": 0.999, "weight_decay": 0.0, "eps": 1e-8, "amsgrad": False,
        "maximize": False}
"""torch.optim.Adam's defaults with the trainer's learning rate."""
POLYAK = DDPGConfig().polyak
"""The paper's 0.999: each soft update moves a target 0.001 of the way."""


def stacked_parameters(members: int) -> list[torch.Tensor]:
    """The actor's and the critic's stacked weights and biases, (K, in, out) and (K, out)."""
    c = DDPGConfig()
    tensors = []
    d = DEFAULT_SIZES
    for sizes in ([d.actor_dim, *c.hidden, d.action_dim], [d.critic_state_dim(c) + d.action_dim, *c.hidden, 1]):
        for fan_in, fan_out in itertools.pairwise(sizes):
            tensors += [torch.randn(members, fan_in, fan_out) * 0.05, torch.randn(members, fan_out) * 0.05]
    return tensors


class Variants:
    def __init__(self, members: int):
        self.k = members
        self.p = stacked_parameters(members)
        self.g = [torch.randn_like(p) * 1e-3 for p in self.p]
        self.m = [torch.zeros_like(p) for p in self.p]
        self.v = [torch.zeros_like(p) for p in self.p]
        self.t = [p.clone() for p in self.p]
        self.steps = [torch.tensor(0.0) for _ in self.p]
        self.member_steps = [[torch.tensor(0.0) for _ in self.p] for _ in range(members)]

    def stacked(self):
        torch._foreach_add_(self.steps, 1)
        torch._fused_adam_(self.p, self.g, self.m, self.v, [], self.steps, **ADAM)
        soft_update(self.t, self.p, POLYAK)

    def member_chunked(self):
        for k in range(self.k):
            steps = self.member_steps[k]
            torch._foreach_add_(steps, 1)
            views = [p[k] for p in self.p]
            torch._fused_adam_(views, [g[k] for g in self.g], [m[k] for m in self.m], [v[k] for v in self.v], [],
                               steps, **ADAM)
            soft_update([t[k] for t in self.t], views, POLYAK)

    def tensor_interleaved(self):
        torch._foreach_add_(self.steps, 1)
        for i in range(len(self.p)):
            torch._fused_adam_([self.p[i]], [self.g[i]], [self.m[i]], [self.v[i]], [], [self.steps[i]], **ADAM)
            soft_update([self.t[i]], [self.p[i]], POLYAK)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ks", type=int, nargs="+", default=[1, 5, 9])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, best of {args.repeats}, "
          f"variants interleaved, CPU ms an agent-step")
    evict = torch.randn(12_000_000)                  # 48 MB, more than the last-level cache
    with flushed_denormals():
        for k in args.ks:
            variants = Variants(k)
            names = ("stacked", "member_chunked", "tensor_interleaved")
            best = dict.fromkeys(names, math.inf)
            for name in names:
                getattr(variants, name)()            # warm-up
            for _ in range(args.repeats):
                for name in names:
                    total = 0.0
                    for _ in range(6):
                        evict.add_(1.0)
                        start = time.process_time()
                        getattr(variants, name)()
                        total += time.process_time() - start
                    best[name] = min(best[name], total / 6 / k * 1000)
            print(f"K={k}: " + ", ".join(f"{name.replace('_', '-')} {ms:5.2f} ({ms / best['stacked']:4.2f} x)"
                                        for name, ms in best.items()))


if __name__ == "__main__":
    main()
