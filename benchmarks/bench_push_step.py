"""Where a push step's time goes: pymunk's physics, our Python around it, the observation, the maps.

Run: OMP_NUM_THREADS=1 python benchmarks/bench_push_step.py [--pushes 600] [--reward sparse] [--baseline GIT_REF]

Random pushes on random scenes (the same ones in every run), each ``env.step`` timed whole (CPU time of the
process), then once more with the parts timed apart (a few per cent slower, for the timers):

* physics -- Chipmunk's ``cpSpaceStep`` (the C solver), the floor of a push: timed by a stand-in for pymunk's
  ``_chipmunk.lib`` whose ``cpSpaceStep`` is timed (so the same call is timed whether the code steps through
  ``Space.step`` or calls the C function), less the timer's own cost a call (calibrated on a trivial C call);
* stroke and settle loop -- our Python around it: driving the finger, the still-and-overlap checks;
* p1 search -- where the finger comes down, and the invalid-push check;
* observation -- the heightmap, the masks, the full state (``observation.observe``);
* maps -- the ES/LES decision of a shaped reward (none with the sparse reward);
* end test -- singulated, fell, invalid (``terminal.terminal_reason``);
* other -- the rest of ``env.step`` (copies of the views into ``info``, the action check).

The last line is the push step's mean over the physics' mean: how many times its floor a push costs.

``--baseline REF`` times the singlib of another commit the same way, alternating the two in fresh processes
(``--rounds`` each), so that both see the same machine load; it prints each side's medians and their ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

clock = time.process_time
"""CPU time of this process: what a push costs, whatever else the machine is running (wall time on a shared
machine mostly measures the others)."""
PARTS = ("physics", "stroke and settle loop", "p1 search", "observation", "maps", "end test", "other")


def measure(pushes: int, reward: str, seed: int = 0) -> dict:
    """Median CPU ms a push: whole (uninstrumented), then the parts (their means, which add up to the mean step)."""
    import pymunk.space

    from singlib import env as env_module
    from singlib import rewards, sim

    env = env_module.SingulationEnv(reward=reward)

    def run(count):
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        episode, times = 0, []
        while len(times) < count:
            action = rng.uniform(-1, 1, 2)
            start = clock()
            _, _, terminated, truncated, _ = env.step(action)
            times.append(clock() - start)
            if terminated or truncated:
                episode += 1
                env.reset(seed=seed + episode)
        return times

    run(50)                                                   # warm-up: imports, caches
    whole = run(pushes)
    spent = dict.fromkeys(PARTS, 0.0)
    patched = []

    def timed(owner, name, part):
        original = getattr(owner, name)

        def wrapper(*args, **kwargs):
            start = clock()
            try:
                return original(*args, **kwargs)
            finally:
                spent[part] += clock() - start
        setattr(owner, name, wrapper)
        patched.append((owner, name, original))

    solver_calls = [0]
    timed_lib = _TimedSolver(pymunk.space.lib, spent, solver_calls)
    patched.append((pymunk.space, "lib", pymunk.space.lib))
    pymunk.space.lib = timed_lib                              # what Space.step calls
    if hasattr(sim, "chipmunk"):                              # what the simulator calls directly, if it does
        patched.append((sim, "chipmunk", sim.chipmunk))
        sim.chipmunk = timed_lib
    timed(env_module, "plan_push", "p1 search")
    timed(env_module, "finger_lands_on_object", "p1 search")
    timed(env_module, "observe", "observation")
    timed(env_module, "terminal_reason", "end test")
    timed(rewards, "es_decision", "maps")
    timed(rewards, "les_decision", "maps")
    stroke_and_settle = {"push", "settle"}
    for name in stroke_and_settle:
        timed(sim.Simulator, name, "stroke and settle loop")
    try:
        parts_run = run(pushes)
    finally:
        for owner, name, original in reversed(patched):
            setattr(owner, name, original)
    inside, outside = _timer_cost_per_call()
    total = float(np.sum(parts_run)) - solver_calls[0] * (inside + outside)     # the push steps, less the timing
    spent["physics"] -= solver_calls[0] * inside
    # The physics ran inside push and settle, and so did the timing of it, outside its own window.
    spent["stroke and settle loop"] -= spent["physics"] + solver_calls[0] * (inside + outside)
    spent["other"] = total - sum(v for k, v in spent.items() if k != "other")
    return {"push_step_ms": float(np.median(whole) * 1e3), "mean_step_ms": float(np.mean(whole) * 1e3),
            "parts_ms": {k: v / pushes * 1e3 for k, v in spent.items()}, "pushes": pushes, "reward": reward,
            "solver_calls_per_push": solver_calls[0] / pushes}


class _TimedSolver:
    """A stand-in for pymunk's ``_chipmunk.lib``: every C function as it is, ``cpSpaceStep`` timed into
    ``spent["physics"]`` (CPU seconds) and counted in ``calls[0]``."""

    def __init__(self, lib, spent: dict, calls: list):
        for name in dir(lib):
            setattr(self, name, getattr(lib, name))
        self.cpSpaceStep = _timed(lib.cpSpaceStep, spent, calls)


def _timed(function, spent: dict, calls: list):
    """``function`` with its CPU time added to ``spent["physics"]`` and its calls counted in ``calls[0]``."""
    def wrapper(*args):
        start = clock()
        try:
            return function(*args)
        finally:
            spent["physics"] += clock() - start
            calls[0] += 1
    return wrapper


def _timer_cost_per_call(calls: int = 200_000) -> tuple[float, float]:
    """CPU seconds the timing adds to a call, (inside its own window, outside it): a trivial C call
    (``cpSpaceGetIterations``) timed as ``_timed`` times the solver, against the same calls untimed."""
    import pymunk
    from pymunk._chipmunk import lib

    handle = pymunk.Space()._space
    spent = {"physics": 0.0}
    timed_trivial = _timed(lib.cpSpaceGetIterations, spent, [0])
    start = clock()
    for _ in range(calls):
        timed_trivial(handle)
    whole = clock() - start
    start = clock()
    for _ in range(calls):
        lib.cpSpaceGetIterations(handle)
    alone = clock() - start
    inside = max(spent["physics"] - alone, 0.0) / calls               # the window held the call, and this
    return inside, max((whole - alone) / calls - inside, 0.0)         # all the timing added, less the inside


def table(results: dict[str, dict]) -> str:
    names = list(results)
    lines = [f"{'CPU ms a push':<28}" + "".join(f"{n:>16}" for n in names)
             + ("   ratio" if len(names) == 2 else "")]

    def row(label, values):
        ratio = f"   {values[1] / values[0]:5.2f}" if len(values) == 2 and values[0] > 0 else ""
        return f"{label:<28}" + "".join(f"{v:16.3f}" for v in values) + ratio

    lines.append(row("push step (median)", [results[n]["push_step_ms"] for n in names]))
    lines.append(row("push step (mean)", [results[n]["mean_step_ms"] for n in names]))
    for part in PARTS:
        lines.append(row(f"  {part} (mean)", [results[n]["parts_ms"][part] for n in names]))
    lines.append(row("push step / physics (means)",
                     [results[n]["mean_step_ms"] / results[n]["parts_ms"]["physics"] for n in names]))
    return "\n".join(lines)


def _subprocess_measure(root: Path, pushes: int, reward: str) -> dict:
    code = (f"import json, sys; sys.path.insert(0, {str(root)!r}); sys.path.insert(1, {str(Path(__file__).parent)!r});"
            f" from bench_push_step import measure; print(json.dumps(measure({pushes}, {reward!r})))")
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _median_of(runs: list[dict]) -> dict:
    return {"push_step_ms": float(np.median([r["push_step_ms"] for r in runs])),
            "mean_step_ms": float(np.median([r["mean_step_ms"] for r in runs])),
            "parts_ms": {p: float(np.median([r["parts_ms"][p] for r in runs])) for p in PARTS}}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pushes", type=int, default=600)
    parser.add_argument("--reward", default="sparse", choices=("sparse", "es", "les"))
    parser.add_argument("--baseline", help="a git ref whose singlib to time beside this one (e.g. main)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating fresh processes per side (--baseline)")
    args = parser.parse_args(argv)
    here = Path(__file__).resolve().parents[1]
    if not args.baseline:
        sys.path.insert(0, str(here))
        print(table({"this tree": measure(args.pushes, args.reward)}))
        return
    with tempfile.TemporaryDirectory() as folder:
        archive = subprocess.run(["git", "-C", str(here), "archive", args.baseline, "singlib"], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
        runs = {f"baseline {args.baseline}": [], "this tree": []}
        for _ in range(args.rounds):
            runs[f"baseline {args.baseline}"].append(_subprocess_measure(Path(folder), args.pushes, args.reward))
            runs["this tree"].append(_subprocess_measure(here, args.pushes, args.reward))
    print(f"{args.pushes} random pushes ({args.reward} reward), medians of {args.rounds} alternating processes a side")
    print(table({name: _median_of(r) for name, r in runs.items()}))


if __name__ == "__main__":
    main()
