"""Run-level check of the batched trainer: do ensemble-trained agents succeed like separately trained ones?

    OMP_NUM_THREADS=1 python experiments/ensemble_vs_single.py --out runs/ensemble_vs_single \
        [--transitions 10000] [--seeds 0 1 2 3 4] [--reward sparse] [--epochs 5] [--batch-size 32]

Trains the same agents (one reward, several seeds) twice on the same data and the same autoencoder (the shipped
one unless --autoencoder is given): once as one batched slice (``singlib.training.train_slice``, K = number of
seeds) and once one by one with the single-agent trainer (``train_agent``). Both pick their best epoch on the
same validation scenes; every best actor is then evaluated on the evaluation scenes. Printed: the success of
every seed both ways, the mean and standard deviation over seeds of each, the mean difference, and the largest
weight difference of the final networks. The two are the same algorithm; they agree to float rounding at the
first steps and drift apart as rounding differences grow (Adam), so the test is whether their success rates
agree within the seed-to-seed spread. Everything is written to --out (resumable: finished agents and
evaluations are reused); the summary to --out/summary.json.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch
from scipy.stats import ttest_ind

from singlib.agents import POLICY_OF_SCHEME, run_name, shipped_model
from singlib.config import DDPGConfig
from singlib.dataset import collect
from singlib.evaluation import evaluate, load_results, save_results
from singlib.training import train_agent, train_slice


def evaluated(actor: Path, policy: str, episodes: int, workers: int) -> float:
    """Success rate of an actor file on the evaluation scenes (cached beside it)."""
    cache = actor.parent / f"evaluation_{episodes}.json"
    if cache.exists():
        return load_results(cache)["success_rate"]
    results = evaluate(policy, episodes=episodes, workers=workers, model=str(actor), progress=False)
    save_results(results, cache)
    return results["success_rate"]


def final_weight_difference(a: Path, b: Path) -> float:
    na = torch.load(a / "last.pt", map_location="cpu", weights_only=True)["networks"]
    nb = torch.load(b / "last.pt", map_location="cpu", weights_only=True)["networks"]
    return max((x - y).abs().max().item()
               for net in na for x, y in zip(na[net].values(), nb[net].values(), strict=True))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--dataset", type=Path, default=None, help="default: collect --transitions into OUT/dataset")
    parser.add_argument("--transitions", type=int, default=10_000)
    parser.add_argument("--autoencoder", type=Path, default=shipped_model("autoencoder"))
    parser.add_argument("--reward", default="sparse", choices=tuple(POLICY_OF_SCHEME))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--validation-scenes", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2, help="evaluation processes")
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = args.dataset or args.out / "dataset"
    if args.dataset is None:
        collect(args.transitions, dataset, seed=0, workers=args.workers, progress=False)
    schedule = DDPGConfig(epochs=args.epochs, batch_size=args.batch_size)
    policy = POLICY_OF_SCHEME[args.reward]

    train_slice(dataset, args.autoencoder, args.out / "ensemble", [(args.reward, s) for s in args.seeds],
                ddpg=schedule, validation_scenes=args.validation_scenes, progress=False)
    for seed in args.seeds:
        train_agent(dataset, args.autoencoder, args.reward, args.out / "single" / run_name(policy, seed),
                    replace(schedule, seed=seed), validation_scenes=args.validation_scenes, progress=False)

    rows = []
    for seed in args.seeds:
        name = run_name(policy, seed)
        ensemble, single = args.out / "ensemble" / name, args.out / "single" / name
        rows.append({"seed": seed,
                     "ensemble": evaluated(ensemble / "actor.pt", policy, args.episodes, args.workers),
                     "single": evaluated(single / "actor.pt", policy, args.episodes, args.workers),
                     "ensemble_best_epoch": json.loads((ensemble / "report.json").read_text(
                         encoding="utf-8"))["best_epoch"],
                     "single_best_epoch": json.loads((single / "report.json").read_text(
                         encoding="utf-8"))["best_epoch"],
                     "final_weight_difference": final_weight_difference(ensemble, single)})
    ens, sin = np.array([r["ensemble"] for r in rows]), np.array([r["single"] for r in rows])
    summary = {"args": {k: str(v) for k, v in vars(args).items()}, "rows": rows,
               "ensemble_mean": float(ens.mean()), "ensemble_std": float(ens.std(ddof=1)),
               "single_mean": float(sin.mean()), "single_std": float(sin.std(ddof=1)),
               "mean_difference": float(ens.mean() - sin.mean()),
               "welch_p": float(ttest_ind(ens, sin, equal_var=False).pvalue)}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    print(f"{policy}, {len(args.seeds)} seeds, {args.epochs} epochs at batch {args.batch_size} on {dataset}; "
          f"success on {args.episodes} evaluation scenes:")
    print("| seed | ensemble % | single % | best epoch (ens / single) | final max weight difference |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['seed']} | {100 * r['ensemble']:.1f} | {100 * r['single']:.1f} | {r['ensemble_best_epoch']} / "
              f"{r['single_best_epoch']} | {r['final_weight_difference']:.3g} |")
    print(f"ensemble {100 * summary['ensemble_mean']:.1f} ± {100 * summary['ensemble_std']:.1f} %, single "
          f"{100 * summary['single_mean']:.1f} ± {100 * summary['single_std']:.1f} % (mean ± std over seeds); "
          f"difference of the means {100 * summary['mean_difference']:+.1f} points (Welch t-test over seeds "
          f"p = {summary['welch_p']:.2f})")


if __name__ == "__main__":
    main()
