"""How long the learning takes on one CPU thread: autoencoder images/s and DDPG gradient steps/s.

    OMP_NUM_THREADS=1 python benchmarks/bench_learning.py [--repeats 3] [--ae-images 320] [--ddpg-steps 400]

The DDPG table also gives the batch-32 step at 1 and 2 threads, fp32 and bf16 autocast, and the
profiled matrix-multiply floor. Both headline numbers come from the real training functions
(train_autoencoder, train_ddpg) on synthetic data of the real shapes, timed end to end (shuffling,
batching, progress bar off). Each is the best
of ``--repeats`` runs, since other processes on a shared machine only ever make a run slower.
Projections: one AE epoch of 100 000 images; DDPG 50 epochs over 100 000 transitions, against the
goal of 15 minutes per agent.
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from singlib.autoencoder import AutoencoderConfig, encode, train_autoencoder
from singlib.ddpg import DDPGConfig
from singlib.ddpg_training import train_ddpg
from singlib.config import DEFAULT_SIZES

DATASET = 100_000
"""Transitions (and, for the AE, images) the projections are made for (the paper's 100 K transitions, section IV-B)."""
GOAL_MINUTES = 15.0
"""Target wall time for training one DDPG agent."""


def synthetic_codes(n: int, seed: int = 0) -> np.ndarray:
    """uint8 (n, 128, 128) scenes: a few obstacle rectangles (2) and one target (1)."""
    rng = np.random.default_rng(seed)
    codes = np.zeros((n, 128, 128), np.uint8)
    for scene in codes:
        for value, count in ((2, rng.integers(6, 12)), (1, 1)):
            for _ in range(count):
                h, w = rng.integers(5, 16, 2)
                r, c = rng.integers(0, 128 - h), rng.integers(0, 128 - w)
                scene[r:r + h, c:c + w] = value
    return codes


def synthetic_transitions(n: int, actor_dim: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    f32 = np.float32
    return {"actor_obs": rng.normal(size=(n, actor_dim)).astype(f32),
            "full_state": rng.normal(size=(n, 144)).astype(f32),
            "action": rng.uniform(-1, 1, (n, 2)).astype(f32),
            "reward": rng.normal(size=n).astype(f32),
            "done": rng.random(n) < 0.2,
            "next_actor_obs": rng.normal(size=(n, actor_dim)).astype(f32),
            "next_full_state": rng.normal(size=(n, 144)).astype(f32)}


def best_of(repeats: int, fn) -> float:
    return min(fn() for _ in range(repeats))


def bench_autoencoder(n_images: int, repeats: int, batch_size: int) -> float:
    """Training images per second at this batch size (one epoch of n_images, 1 validation image)."""
    codes = synthetic_codes(n_images + 1)
    config = AutoencoderConfig(epochs=1, batch_size=batch_size)

    def run():
        start = time.perf_counter()
        train_autoencoder(codes[:-1], codes[-1:], config, progress=False)
        return time.perf_counter() - start

    train_autoencoder(codes[:batch_size], codes[-1:], config, progress=False)     # warm-up
    return n_images / best_of(repeats, run)


def bench_encode(n_images: int, repeats: int) -> float:
    codes = synthetic_codes(n_images)
    model, _ = train_autoencoder(codes[:8], codes[:1], AutoencoderConfig(epochs=1), progress=False)
    encode(model, codes[:8])

    def run():
        start = time.perf_counter()
        encode(model, codes)
        return time.perf_counter() - start

    return n_images / best_of(repeats, run)


def bench_ddpg(batch_size: int, steps: int, repeats: int) -> float:
    """Gradient steps per second of train_ddpg (3 x 512, actor input 260) at this batch size."""
    config = DDPGConfig(batch_size=batch_size, epochs=1)
    data = synthetic_transitions(batch_size * steps, DEFAULT_SIZES.actor_dim)
    small = {k: v[:batch_size * 5] for k, v in data.items()}
    train_ddpg(small, config, progress=False)                                        # warm-up

    def run():
        start = time.perf_counter()
        train_ddpg(data, config, progress=False)
        return time.perf_counter() - start

    return steps / best_of(repeats, run)


def matmul_share(batch_size: int, steps: int = 100) -> tuple[float, float]:
    """(matrix-multiply ms, total ms) per DDPG gradient step, from the torch profiler's self CPU times.

    The multiplies (aten::addmm, aten::mm) cannot be made cheaper by Python-side changes: their time at fp32
    on one core is the floor of a step at this batch size.
    """
    from torch.profiler import profile

    from singlib.ddpg import DDPGAgent, make_optimizers, to_tensors, update

    config = DDPGConfig(batch_size=batch_size)
    agent = DDPGAgent(config)
    actor_opt, critic_opt = make_optimizers(agent)
    data = synthetic_transitions(batch_size, DEFAULT_SIZES.actor_dim)
    batch = to_tensors(data)
    for _ in range(20):
        update(agent, actor_opt, critic_opt, batch)
    with profile() as prof:
        for _ in range(steps):
            update(agent, actor_opt, critic_opt, batch)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    matmul = sum(e.self_cpu_time_total for e in events if e.key in ("aten::addmm", "aten::mm"))
    return matmul / steps / 1000, total / steps / 1000


def step_ms(batch_size: int, threads: int, bf16: bool, steps: int = 150, repeats: int = 3) -> float:
    """Milliseconds per DDPG gradient step (best of repeats) with this many torch threads, fp32 or bf16 autocast."""
    from singlib.ddpg import DDPGAgent, make_optimizers, to_tensors, update

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        config = DDPGConfig(batch_size=batch_size)
        agent = DDPGAgent(config)
        actor_opt, critic_opt = make_optimizers(agent)
        batch = to_tensors(synthetic_transitions(batch_size, DEFAULT_SIZES.actor_dim))
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            for _ in range(30):
                update(agent, actor_opt, critic_opt, batch)
            best = math.inf
            for _ in range(repeats):
                start = time.perf_counter()
                for _ in range(steps):
                    update(agent, actor_opt, critic_opt, batch)
                best = min(best, (time.perf_counter() - start) / steps)
        return 1000 * best
    finally:
        torch.set_num_threads(previous)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ae-images", type=int, default=320)
    parser.add_argument("--ddpg-steps", type=int, default=400)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS')}, best of {args.repeats}")

    print("\n== autoencoder (128 x 128, 16-32-64-128, latent 256) ==")
    default_batch = AutoencoderConfig().batch_size
    for batch in (default_batch, 64):
        rate = bench_autoencoder(args.ae_images, args.repeats, batch)
        tag = " (default)" if batch == default_batch else ""
        print(f"train, batch {batch:3d}{tag}: {rate:6.1f} images/s -> one epoch of {DATASET:,} images: "
              f"{DATASET / rate / 60:5.1f} min")
    rate = bench_encode(4 * args.ae_images, args.repeats)
    print(f"encode (eval, no grad): {rate:6.0f} images/s -> {2 * DATASET:,} images (obs + next obs): "
          f"{2 * DATASET / rate / 60:4.1f} min")

    print(f"\n== DDPG (3 x 512, actor 260 -> 2, critic 146 -> 1), 50 epochs x {DATASET:,} transitions ==")
    epochs = DDPGConfig().epochs
    results = {}
    for batch in (32, 64, 128, 256):
        rate = bench_ddpg(batch, max(args.ddpg_steps * 32 // batch, 50), args.repeats)
        minutes = epochs * math.ceil(DATASET / batch) / rate / 60
        results[batch] = minutes
        print(f"batch {batch:3d}: {rate:6.1f} steps/s = {rate * batch:7.0f} transitions/s -> "
              f"{minutes:5.1f} min for {epochs} epochs ({'meets' if minutes <= GOAL_MINUTES else 'misses'} "
              f"the {GOAL_MINUTES:.0f}-min goal)")
    matmul_ms, total_ms = matmul_share(32)
    floor = epochs * math.ceil(DATASET / 32) * matmul_ms / 1000 / 60
    print(f"batch  32, profiled: matrix multiplies {matmul_ms:.1f} of {total_ms:.1f} ms a step -> "
          f"{floor:.1f} min for {epochs} epochs in the multiplies alone (fp32, one core)")
    for threads in (1, 2):
        for bf16 in (False, True):
            ms = step_ms(32, threads, bf16)
            print(f"batch  32, {threads} thread(s), {'bf16 autocast' if bf16 else 'fp32'}: {ms:5.2f} ms a step -> "
                  f"{epochs * math.ceil(DATASET / 32) * ms / 1000 / 60:5.1f} min for {epochs} epochs")
    if results[32] > GOAL_MINUTES:
        ok = [b for b, m in results.items() if m <= GOAL_MINUTES]
        print(f"batch 32 misses the goal by {results[32] - GOAL_MINUTES:.1f} min "
              f"(x{results[32] / GOAL_MINUTES:.2f}); "
              + (f"smallest measured batch that meets it: {min(ok)}" if ok else "no measured batch meets it"))


if __name__ == "__main__":
    main()
