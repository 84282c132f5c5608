"""How long the latent env's encoder takes for one state with torch's default threads and with one thread.

    python benchmarks/bench_latent_threads.py [--states 60] [--repeats 3]

``singlib/SingulationLatent-v0`` encodes one 128 x 128 image a step. The script times ``latent_observation`` on one
state, side by side in one process, with every core's torch threads, with one thread set for the whole process,
and with the env's default (one thread for the encoding only, ``torch_threads(1)`` around it, the caller's count
restored). It prints milliseconds a state and the ratio to the one-thread time: docs/gymnasium.md quotes them.
"""

from __future__ import annotations

import argparse
import os
import time

import torch

from singlib.wrappers import ENCODER_THREADS, SingulationLatentEnv, latent_observation


def per_state_ms(env, views, states: int, threads) -> float:
    start = time.perf_counter()
    for _ in range(states):
        latent_observation(env.actor_input, views, threads)
    return (time.perf_counter() - start) / states * 1e3


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    env = SingulationLatentEnv()
    env.reset(seed=0)
    views = env.state_views()
    latent_observation(env.actor_input, views)                  # warm up
    print(f"{cores} cores; ms a state (best of {args.repeats} runs of {args.states} states)")
    results = {}
    settings = (("every core's threads", cores, None), ("one thread, whole process", 1, None),
                ("the env's default (one, scoped)", cores, ENCODER_THREADS))
    for label, process_threads, scoped in settings:
        torch.set_num_threads(process_threads)
        results[label] = min(per_state_ms(env, views, args.states, scoped) for _ in range(args.repeats))
        assert torch.get_num_threads() == process_threads, "the scoped count is restored"
    torch.set_num_threads(cores)
    one = results["one thread, whole process"]
    for label, ms in results.items():
        print(f"  {label:34s} {ms:6.1f} ms   x{ms / one:.2f} the one-thread time")


if __name__ == "__main__":
    main()
