"""Time the empty space map and the ES / LES decisions on 128 x 128 cluttered scenes.

Run: OMP_NUM_THREADS=1 python benchmarks/bench_heuristics.py [--calls 500] [--episodes 30]
Prints the median (and 90th percentile) time per call in milliseconds.

``--episodes N`` also runs the ES and the LES policy on N evaluation scenes as an evaluation does (the record's
``decide_both`` on every state, then the policy's own decision, then the push) and prints the CPU ms a push of
each part, the pushes an episode and the ms an episode. For a before / after, run it with ``PYTHONPATH`` at
another checkout's root and at this one, alternating.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import singlib
from singlib.config import SingulationConfig
from singlib.env import SingulationEnv
from singlib.heuristics import decide_both, empty_space_map, es_action, les_action
from singlib.rollout import scene_seeds


def random_scene(rng: np.random.Generator, n: int = 128, n_obstacles: int = 13) -> np.ndarray:
    """A visual state: a target box near the centre and rotated obstacle boxes around it (2-6 cm sides)."""
    rows, cols = np.mgrid[0:n, 0:n] + 0.5
    V = np.zeros((n, n), np.float32)

    def paint(centre, half, yaw, value):
        c, s = np.cos(yaw), np.sin(yaw)
        u = c * (cols - centre[1]) + s * (rows - centre[0])
        v = -s * (cols - centre[1]) + c * (rows - centre[0])
        V[(np.abs(u) <= half[0]) & (np.abs(v) <= half[1])] = value

    target = n / 2 + rng.normal(0, n / 10, 2)
    for _ in range(n_obstacles):
        centre = target + rng.normal(0, n / 6, 2)
        paint(centre, rng.uniform(2.5, 8, 2), rng.uniform(0, np.pi), 1.0)
    paint(target, rng.uniform(2.5, 8, 2), rng.uniform(0, np.pi), 0.5)
    return V


def median_ms(function, scenes, config=None) -> tuple[float, float]:
    times = []
    for V in scenes:
        start = time.perf_counter()
        function(V) if config is None else function(V, config)
        times.append(time.perf_counter() - start)
    times = np.array(times) * 1e3
    return float(np.median(times)), float(np.percentile(times, 90))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=500, help="calls per function (>= 200)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=0, help="evaluation scenes for the per-push cost (0: none)")
    args = parser.parse_args()
    config = SingulationConfig()
    rng = np.random.default_rng(args.seed)
    scenes = [random_scene(rng, config.image_size) for _ in range(max(args.calls, 200))]
    for V in scenes[:20]:                            # warm up OpenCV and the caches
        les_action(V, config)
    print(f"{len(scenes)} scenes of {config.image_size} x {config.image_size}, 13 obstacles each")
    for name, function in [("empty_space_map", empty_space_map), ("es_action", es_action),
                           ("les_action", les_action)]:
        median, p90 = median_ms(function, scenes, None if function is empty_space_map else config)
        print(f"{name:16s} median {median:.3f} ms   p90 {p90:.3f} ms")
    if args.episodes:
        evaluation_pushes(args.episodes, config)


def evaluation_pushes(episodes: int, config: SingulationConfig) -> None:
    """ES's and LES's evaluation episodes on the first ``episodes`` evaluation scenes: CPU ms a push of the
    record (``decide_both``), the policy's act and the env's step, pushes an episode, ms an episode (reset too)."""
    env = SingulationEnv(config)
    seeds = scene_seeds("evaluation", episodes)
    print(f"singlib from {singlib.__file__}; {episodes} evaluation episodes a policy, CPU ms")
    for name, act in (("es", es_action), ("les", les_action)):
        spent, pushes = {"reset": 0.0, "record": 0.0, "act": 0.0, "step": 0.0}, 0
        for seed in seeds:
            start = time.process_time()
            _, info = env.reset(seed=seed)
            spent["reset"] += time.process_time() - start
            done = False
            while not done:
                visual_state = info["visual_state"]
                start = time.process_time()
                decide_both(visual_state, config)
                middle = time.process_time()
                action = act(visual_state, config)
                end = time.process_time()
                _, _, terminated, truncated, info = env.step(action)
                spent["record"] += middle - start
                spent["act"] += end - middle
                spent["step"] += time.process_time() - end
                pushes += 1
                done = terminated or truncated
        per_push = ", ".join(f"{part} {spent[part] / pushes * 1e3:.2f}" for part in ("record", "act", "step"))
        print(f"{name:4s}: a push: {per_push}; {pushes / len(seeds):.2f} pushes an episode; an episode "
              f"{sum(spent.values()) / len(seeds) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
