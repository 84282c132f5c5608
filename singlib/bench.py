"""Speed benchmarks of the world (``singlib bench``): medians on this machine, printed as a table.

* reset: drawing, placing, hugging and settling a random scene, plus its observation;
* push step: ``env.step`` with a random action, including the p1 search, the
  stroke, the settle and the observation;
* raw pymunk steps: ``space.step`` alone on the same scenes, the physics limit;
* empty space map: ``singlib.heuristics.empty_space_map`` on the visited states.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm.auto import tqdm

from .env import SingulationEnv
from .heuristics import empty_space_map


def _median_ms(samples) -> float:
    return float(np.median(samples) * 1e3)


def _raw_physics_step_s(env: SingulationEnv, steps: int = 240) -> float:
    """The physics limit: seconds of one raw pymunk ``space.step`` on the env's current scene, with nothing else."""
    space = env.sim.space
    start = time.perf_counter()
    for _ in range(steps):
        space.step(env.config.time_step)
    return (time.perf_counter() - start) / steps


def run_benchmark(resets: int = 200, pushes: int = 500, seed: int = 0, progress: bool = True) -> dict:
    """Time resets, pushes, raw physics steps and the empty space map; returns the figures as a dict."""
    env = SingulationEnv()
    env.reset(seed=seed)  # warm up imports and caches
    reset_s = []
    for s in tqdm(range(resets), desc="resets", disable=not progress):
        start = time.perf_counter()
        env.reset(seed=seed + s)
        reset_s.append(time.perf_counter() - start)

    rng = np.random.default_rng(seed)
    step_s, physics_steps, raw_step_s, esm_s = [], [], [], []
    env.reset(seed=seed)
    bar = tqdm(total=pushes, desc="pushes", disable=not progress)
    episode = 0
    while len(step_s) < pushes:
        action = rng.uniform(-1, 1, 2)
        start = time.perf_counter()
        _, _, terminated, truncated, info = env.step(action)
        step_s.append(time.perf_counter() - start)
        physics_steps.append(info["sim_steps"])
        start = time.perf_counter()
        empty_space_map(info["visual_state"])
        esm_s.append(time.perf_counter() - start)
        bar.update()
        if terminated or truncated:
            raw_step_s.append(_raw_physics_step_s(env))
            episode += 1
            env.reset(seed=seed + 10_000 + episode)
    bar.close()
    if not raw_step_s:                       # fewer pushes than one episode: the scene the pushes ended on
        raw_step_s.append(_raw_physics_step_s(env))
    raw = float(np.median(raw_step_s))
    return {
        "reset_ms": _median_ms(reset_s),
        "resets_per_s": 1.0 / float(np.median(reset_s)),
        "push_step_ms": _median_ms(step_s),
        "push_steps_per_s": 1.0 / float(np.median(step_s)),
        "physics_steps_per_push": float(np.median(physics_steps)),
        "raw_pymunk_steps_per_s": 1.0 / raw,
        "physics_limit_push_ms": float(np.median(physics_steps)) * raw * 1e3,
        "empty_space_map_ms": _median_ms(esm_s),
        "resets": resets,
        "pushes": pushes,
    }


def format_benchmark(figures: dict) -> str:
    """The figures as a small table."""
    rows = [
        ("reset (median)", f"{figures['reset_ms']:.2f} ms", f"{figures['resets_per_s']:.0f} resets/s"),
        ("push step incl. observation (median)", f"{figures['push_step_ms']:.2f} ms",
         f"{figures['push_steps_per_s']:.0f} pushes/s"),
        ("physics steps in a push (median)", f"{figures['physics_steps_per_push']:.0f}", "stroke + settle"),
        ("raw pymunk space.step", f"{1e6 / figures['raw_pymunk_steps_per_s']:.1f} us",
         f"{figures['raw_pymunk_steps_per_s']:.0f} steps/s"),
        ("physics limit of a push", f"{figures['physics_limit_push_ms']:.2f} ms", "median steps x raw step"),
        ("empty space map (median)", f"{figures['empty_space_map_ms']:.2f} ms", "128 x 128"),
    ]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"{name:<{width}}  {a:>10}  {b}" for name, a, b in rows)
