"""How well do the seed-level tests and intervals behave with 3 and with 5 training seeds a side?

    OMP_NUM_THREADS=1 python benchmarks/seed_tests_calibration.py [--trials 300] \
        [--out results/evidence/calibration.json]

Simulated methods that are *equal* (no true difference): every training seed's true success rate is drawn from
N(mean, seed_sd) (the spread another training run gives an agent), then its 200 evaluation scenes are drawn at that
rate. For each seed count the script prints, over ``--trials`` simulated comparisons:

* how often the 95 % two-level bootstrap interval of the difference (``singlib.stats.seed_level_comparison``) covers
  0 (its coverage: 95 % is the goal; a percentile bootstrap over a handful of seeds covers less);
* how often Welch's t-test over seeds, and the exact permutation test over seeds, reject at 5 % (their false-positive
  rates: at most 5 % is the goal);
* how often the pooled two-proportion test of all episodes rejects at 5 % (it ignores the seed spread);

and, with a true gap of ``--gap`` points, how often each test finds it (its power). The seed spread is results/paper's
own, once for the best checkpoints and once for the last epochs (``committed_seed_sd``). docs/evidence.md quotes the
printed figures; ``--out`` keeps them as strict JSON.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from singlib.files import atomic_write_json, read_json, reseal
from singlib.stats import seed_level_comparison, two_proportion_test

ROOT = Path(__file__).resolve().parents[1]


def committed_seed_sd(file: str) -> float:
    """The training seed's own spread of success in results/paper (``file``: aggregates.json, best checkpoints, or
    aggregates_last.json): the per-seed rates' variance, pooled over RL, RL-ES and RL-LES, less the binomial
    variance that 200 scenes add to any one rate (floored at 0)."""
    aggregates = read_json(ROOT / "results" / "paper" / file, "aggregates")
    observed, scene_noise = [], []
    for policy in ("rl", "rl-es", "rl-les"):
        rates = np.array(aggregates[policy]["success_per_seed"])
        observed.append(np.var(rates, ddof=1))
        scene_noise.append(np.mean(rates * (1 - rates)) / (aggregates[policy]["episodes"] / len(rates)))
    return float(np.sqrt(max(0.0, np.mean(observed) - np.mean(scene_noise))))


def simulate(seeds: int, gap: float, trials: int, mean: float, seed_sd: float, scenes: int, rng) -> dict:
    covered = welch = permutation = pooled = 0
    for _ in range(trials):
        sides = []
        for shift in (gap, 0.0):
            rates = np.clip(rng.normal(mean + shift, seed_sd, seeds), 0, 1)
            sides.append([rng.random(scenes) < r for r in rates])
        test = seed_level_comparison(*sides, resamples=2000, seed=int(rng.integers(2 ** 31)))
        covered += test["ci"][0] <= gap <= test["ci"][1]
        welch += test["p"] < 0.05
        permutation += test["p_permutation"] < 0.05
        rate_a, rate_b = np.mean(sides[0]), np.mean(sides[1])
        pooled += two_proportion_test(rate_a, seeds * scenes, rate_b, seeds * scenes) < 0.05
    return {"seeds": seeds, "gap": gap, "trials": trials, "coverage": covered / trials,
            "welch_rejects": welch / trials, "permutation_rejects": permutation / trials,
            "pooled_rejects": pooled / trials}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300)
    parser.add_argument("--gap", type=float, default=0.057, help="the true gap for the power rows (default: the "
                        "paper's RL-ES - RL, 5.7 points)")
    parser.add_argument("--mean", type=float, default=0.93)
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    rows = []
    print(f"mean success {100 * args.mean:.0f} %, {args.scenes} scenes a seed, {args.trials} simulated comparisons "
          "a row")
    print("checkpoints | seed sd | seeds a side | true gap | interval covers the gap | Welch rejects | "
          "permutation rejects | pooled rejects")
    for checkpoint, file in (("best", "aggregates.json"), ("last", "aggregates_last.json")):
        seed_sd = committed_seed_sd(file)
        for gap in (0.0, args.gap):
            for seeds in (3, 5):
                row = {"checkpoint": checkpoint, "seed_sd": seed_sd,
                       **simulate(seeds, gap, args.trials, args.mean, seed_sd, args.scenes, rng)}
                rows.append(row)
                print(f"{checkpoint:11s} | {100 * seed_sd:7.1f} | {seeds:12d} | {100 * gap:8.1f} | "
                      f"{100 * row['coverage']:23.1f} | {100 * row['welch_rejects']:13.1f} | "
                      f"{100 * row['permutation_rejects']:19.1f} | {100 * row['pooled_rejects']:14.1f}", flush=True)
    print(f"{time.perf_counter() - start:.0f} s")
    if args.out:
        atomic_write_json(args.out, {"mean": args.mean, "scenes": args.scenes, "rows": rows,
                                     "command": "python benchmarks/seed_tests_calibration.py"}, digest=True)
        reseal(Path(args.out).parent)           # a sealed folder (results/evidence) stays sealed


if __name__ == "__main__":
    main()
