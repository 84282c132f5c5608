"""What denormal floats cost a DDPG step: a trained checkpoint's step with and without flushing them to zero.

    OMP_NUM_THREADS=1 python benchmarks/bench_denormals.py RUN/agents/rl_seed0/last.pt [--steps 40]

Loads a checkpoint (networks and Adam states) into the single-agent trainer, counts the denormal floats (nonzero,
below 1.2e-38 in magnitude) in its optimiser state, and times batch-32 steps on synthetic batches of the real
shapes, with ``torch.set_flush_denormal`` off (torch's default) and on, beside a freshly initialised agent.
Times are CPU times of this process (best of 3).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_ensemble import SingleRunner
from bench_learning import synthetic_transitions

from singlib.ddpg_training import CHECKPOINT_FORMAT, read_saved_config
from singlib.files import load_torch_file

SMALLEST_NORMAL = torch.finfo(torch.float32).tiny
"""1.18e-38: float32 values below this in magnitude (and not 0) are denormal."""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path, help="a last.pt of singlib train / train-all")
    parser.add_argument("--steps", type=int, default=40)
    args = parser.parse_args()
    torch.set_num_threads(1)
    checkpoint = load_torch_file(args.checkpoint, CHECKPOINT_FORMAT, "DDPG checkpoint")
    config, sizes = read_saved_config(checkpoint["config"])
    data = synthetic_transitions(32 * 200, sizes.actor_dim)
    fresh, trained = SingleRunner(config, data), SingleRunner(config, data)
    trained.agent.load_state_dict(checkpoint["networks"])
    for optimizer, key in zip(trained.opts, ("actor_optimizer", "critic_optimizer"), strict=True):
        optimizer.load_state_dict(checkpoint[key])
    states = [v for key in ("actor_optimizer", "critic_optimizer") for s in checkpoint[key]["state"].values()
              for v in s.values() if v.dim()]
    denormal = sum(((v.abs() < SMALLEST_NORMAL) & (v != 0)).sum().item() for v in states)
    print(f"{args.checkpoint} (epoch {checkpoint['epoch']}): {denormal:,} denormal floats of "
          f"{sum(v.numel() for v in states):,} in the Adam state")
    try:
        for flush in (False, True):
            torch.set_flush_denormal(flush)
            for name, runner in (("fresh agent", fresh), ("the checkpoint", trained)):
                best = float("inf")
                for _ in range(3):
                    start = time.process_time()
                    for _ in range(args.steps):
                        runner.step()
                    best = min(best, (time.process_time() - start) / args.steps * 1000)
                print(f"flush denormals {'on ' if flush else 'off'}, {name:14s}: {best:6.2f} ms CPU a step")
    finally:
        torch.set_flush_denormal(False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
