"""What recording a push costs: env steps with ``record_frames`` off and on, side by side in one run.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_recording.py [--episodes 40] [--rounds 5]

Each round plays the same random-policy episodes (scenes 0..episodes-1) once with recording off and once
on, in alternating order, and times the ``env.step`` calls only (not the resets). Prints the median over
rounds of the time per push and the frames kept per push; the physics is the same either way
(``tests/test_recording.py`` checks the final states bit for bit).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from singlib.agents import make_policy
from singlib.env import SingulationEnv


def time_pushes(record: bool, episodes: int) -> tuple[float, int, int]:
    """(seconds spent in env.step, pushes, frames kept) over the episodes."""
    env = SingulationEnv(record_frames=record)
    policy = make_policy("random")
    seconds, pushes, frames = 0.0, 0, 0
    for seed in range(episodes):
        policy.reset(seed)
        _, info = env.reset(seed=seed)
        done = False
        while not done:
            action = policy.act(info["visual_state"], info)
            start = time.perf_counter()
            _, _, terminated, truncated, info = env.step(action)
            seconds += time.perf_counter() - start
            pushes += 1
            frames += len(info.get("frames", ()))
            done = terminated or truncated
    return seconds, pushes, frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    if args.episodes < 1 or args.rounds < 1:
        raise SystemExit("bench_recording: --episodes and --rounds must be at least 1")
    per_push = {False: [], True: []}
    frames_per_push = 0.0
    for k in range(args.rounds):
        for record in ((False, True) if k % 2 == 0 else (True, False)):
            seconds, pushes, frames = time_pushes(record, args.episodes)
            per_push[record].append(1e3 * seconds / pushes)
            if record:
                frames_per_push = frames / pushes
    off, on = (float(np.median(per_push[r])) for r in (False, True))
    print(f"{args.episodes} random-policy episodes x {args.rounds} rounds, {pushes} pushes a round")
    print(f"env.step, recording off: {off:.2f} ms a push")
    print(f"env.step, recording on : {on:.2f} ms a push ({frames_per_push:.1f} frames a push)")
    print(f"overhead: {on - off:+.2f} ms a push ({100 * (on / off - 1):+.1f} %)")


if __name__ == "__main__":
    main()
