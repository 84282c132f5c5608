"""The batched trainer on a CUDA GPU: ms per step of a K = 9 ensemble and the paper schedule's projected time.

    python benchmarks/bench_gpu.py [--steps 300] [--members 9]

On a machine where torch sees no CUDA GPU it says so and exits 0 (nothing to measure). On a GPU it trains a
K-member ensemble (the paper's networks, batch 32, fp32 -- TF32 off, as torch's default) on synthetic data of
the real shapes for ``--steps`` steps after a warm-up, and the single-agent trainer's step beside it, with
``torch.cuda.synchronize`` around every timed block; then projects 50 epochs of 100 000 transitions.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_learning import synthetic_transitions

from singlib.ddpg import Batch, DDPGAgent, DDPGConfig, make_optimizers, to_tensors, update
from singlib.ensemble import EnsembleNetworks, StackedData
from singlib.config import DEFAULT_SIZES

DATASET = 100_000
"""Transitions of the paper's dataset: 3 125 steps an epoch at batch 32."""


def timed(step, steps: int) -> float:
    """ms per call of step(), after 20 warm-up calls, the GPU synchronised before and after."""
    for _ in range(20):
        step()
    torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    torch.cuda.synchronize()
    return (time.perf_counter() - start) / steps * 1000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--members", type=int, default=9)
    args = parser.parse_args()
    if not torch.cuda.is_available():
        print(f"no CUDA GPU: torch {torch.__version__} sees none on this machine (torch.cuda.is_available() is "
              "False), so there is nothing to measure; run this on a machine with one")
        return 0
    device = torch.device("cuda")
    print(f"torch {torch.__version__}, {torch.cuda.get_device_name(device)}, TF32 matmul "
          f"{torch.backends.cuda.matmul.allow_tf32}")
    config = DDPGConfig(batch_size=32)
    data = synthetic_transitions(32 * 400, DEFAULT_SIZES.actor_dim)
    n = len(data["reward"])
    rng = np.random.default_rng(0)
    configs = [replace(config, seed=s) for s in range(args.members)]
    rewards = [data["reward"], rng.normal(size=n).astype(np.float32), rng.normal(size=n).astype(np.float32)]
    nets = EnsembleNetworks(configs, DEFAULT_SIZES, device=device)
    stacked = StackedData(data, [rewards[k % 3] for k in range(args.members)], config, device)
    orders = torch.stack([torch.randperm(n, device=device) for _ in configs])
    position = [0]

    def ensemble_step():
        first = position[0] % (n - 32)
        nets.update(stacked.batch(orders[:, first:first + 32]))
        position[0] += 32

    agent = DDPGAgent(config).to(device)
    opts = make_optimizers(agent)
    tensors = to_tensors(data, device)
    order = torch.randperm(n, device=device)

    def single_step():
        first = position[0] % (n - 32)
        update(agent, *opts, Batch(*(t.index_select(0, order[first:first + 32]) for t in tensors)))
        position[0] += 32

    ensemble_ms, single_ms = timed(ensemble_step, args.steps), timed(single_step, args.steps)
    steps = 50 * math.ceil(DATASET / 32)
    print(f"ensemble K={args.members}: {ensemble_ms:.2f} ms a step ({ensemble_ms / args.members:.2f} ms an agent-step)"
          f" -> the paper's schedule (50 epochs x {DATASET:,} transitions, batch 32) for all {args.members} agents: "
          f"{steps * ensemble_ms / 1000 / 60:.1f} min of training steps (validation not included)")
    print(f"single agent: {single_ms:.2f} ms a step -> {args.members} agents one after another: "
          f"{args.members * steps * single_ms / 1000 / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
