"""Why does reward shaping not help our agents? Evaluate ablation runs and tabulate them against each other.

    OMP_NUM_THREADS=1 python experiments/ablations.py --group baseline=DIR --group authors-target=DIR ... \
        [--episodes 200] [--workers 2] [--out results/ablations]
    python experiments/ablations.py --rederive [--out results/ablations]   # the tables again from the counts

Each DIR holds training runs named ``<policy>_seed<k>`` (rl, rl-es, rl-les), as written by
``singlib train`` / ``singlib reproduce``. A run counts once its report.json exists (training
finished). For every run, two checkpoints are evaluated on the evaluation scenes:

* ``best`` -- actor.pt, the epoch of best validation success (what we ship and report);
* ``last`` -- the weights after the final epoch (last.pt), i.e. no checkpoint selection at all.

Evaluations are cached beside the run (evaluation_best.json, evaluation_last.json) and reused.
The out folder gets ablations.json (every number), ablations.md (the tables), ablations.png (the success
of every agent, notebook 10's first figure) and a copy of each
run's log.csv (the validation curves, for notebook 10); it is then sealed (``singlib.files.seal``: one SHA256SUMS a
folder). The commands that trained the ablation runs are in experiments/README.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from singlib.agents import LEARNED_POLICIES, parse_run_name
from singlib.dataset import load_dataset, outcomes_by_agreement
from singlib.ddpg_training import REGENERATE_CHECKPOINT, read_log
from singlib.evaluation import aggregate, compare_success, evaluate, load_results, save_results
from singlib.figures import ablation_figure, save_figure
from singlib.files import atomic_copy, atomic_write_json, atomic_write_text, read_json, seal, write_digest
from singlib.reproduce import CHECKPOINTS, PAPER
from singlib.stats import p_value_text, two_level_bootstrap
from singlib.training import save_last_actor


def policy_and_seed(run: Path) -> tuple[str, int]:
    """('rl-es', 2) of a run folder named rl-es_seed2."""
    return parse_run_name(run.name)


def finished_runs(folder: Path) -> dict[str, list[Path]]:
    """{policy: [run dirs, by seed]} of the runs in folder whose training has finished."""
    runs = {policy: [] for policy in LEARNED_POLICIES}
    for report in sorted(folder.glob("*_seed*/report.json")):
        policy, _ = policy_and_seed(report.parent)
        if policy in runs:
            runs[policy].append(report.parent)
    return runs


def last_actor(run: Path) -> Path:
    """Write run/actor_last.pt from last.pt (the final epoch's weights) once; returns its path."""
    path = run / "actor_last.pt"
    if not path.exists():
        report = json.loads((run / "report.json").read_text(encoding="utf-8"))
        save_last_actor(run, report, regenerate=REGENERATE_CHECKPOINT)
    return path


def evaluate_run(run: Path, checkpoint: str, episodes: int, workers: int) -> dict:
    """The run's results dict on the evaluation scenes for one checkpoint (cached in the run folder)."""
    cache = run / f"evaluation_{checkpoint}.json"
    if cache.exists():
        results = load_results(cache)
        if results["episodes"] == episodes:
            return results
    policy, _ = policy_and_seed(run)
    model = run / "actor.pt" if checkpoint == "best" else last_actor(run)
    results = evaluate(policy, episodes=episodes, workers=workers, model=str(model), progress=False)
    save_results(results, cache)
    return results


def validation_summary(run: Path) -> dict:
    """What the validation curve says about checkpoint choice: best epoch, how many epochs tie the best, final."""
    log = read_log(run / "log.csv")
    scores = np.asarray(log["validation"], float)
    best = float(np.nanmax(scores))
    return {"epochs": len(scores), "best_validation": best, "best_epoch": int(np.nanargmax(scores)) + 1,
            "epochs_at_best": int(np.sum(scores == best)), "final_validation": float(scores[-1]),
            "validation_std_last_half": float(np.std(scores[len(scores) // 2:], ddof=1)),
            "train_minutes": float(np.nansum(log["seconds"]) / 60)}


def analyse_group(folder: Path, episodes: int, workers: int, copy_logs_to: Path | None) -> dict:
    out = {}
    for policy, runs in finished_runs(folder).items():
        if not runs:
            continue
        entry = {"seeds": [policy_and_seed(r)[1] for r in runs],
                 "validation": [validation_summary(r) for r in runs]}
        for checkpoint in CHECKPOINTS:
            results = [evaluate_run(r, checkpoint, episodes, workers) for r in runs]
            entry[checkpoint] = {k: v for k, v in aggregate(results).items() if k != "policy"}
        out[policy] = entry
        if copy_logs_to is not None:
            for r in runs:
                (copy_logs_to / r.name).mkdir(parents=True, exist_ok=True)
                atomic_copy(r / "log.csv", copy_logs_to / r.name / "log.csv")
                atomic_copy(r / "config.json", copy_logs_to / r.name / "config.json")
    add_versus_rl(out)
    return out


def add_versus_rl(group: dict) -> None:
    """The shaped agents' ``versus_rl``: ``compare_success`` over training seeds, each checkpoint."""
    for shaped in ("rl-es", "rl-les"):
        if shaped in group and "rl" in group:
            for checkpoint in CHECKPOINTS:
                group[shaped][checkpoint]["versus_rl"] = compare_success(group[shaped][checkpoint],
                                                                         group["rl"][checkpoint])


def rederive(path: Path) -> dict:
    """ablations.json's statistics computed again from its own counts (after a statistic changed): each seed's
    successes are success rate x scenes, and the two-level bootstrap and the tests over seeds need no more (the
    order of a seed's scenes does not enter them). The evaluations themselves are not needed."""
    record = read_json(path, "ablations record")
    for group in record["groups"].values():
        for entry in group.values():
            for checkpoint in CHECKPOINTS:
                a = entry[checkpoint]
                scenes = a["episodes"] // a["seeds"]
                outcomes = [np.arange(scenes) < round(rate * scenes) for rate in a["success_per_seed"]]
                a["success_seed_ci"] = list(two_level_bootstrap(outcomes))
                a.pop("versus_rl", None)
        add_versus_rl(group)
    return record


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def markdown(groups: dict, descriptions: dict) -> str:
    lines = ["# Ablations: why shaping does not help our agents", "",
             "Success on the 200 evaluation scenes (%). `best` = the checkpoint of best validation success "
             "(50 validation scenes, disjoint from the evaluation ones); `last` = the final epoch's weights. "
             "Δ vs RL: difference in points, with Welch's t-test and the exact permutation test over training "
             "seeds (the unit of a method comparison, docs/evidence.md; with 3 seeds a side the permutation test "
             "cannot go below p = 0.1).", ""]
    for name, group in groups.items():
        lines += [f"## {name}", "", descriptions.get(name, ""), "",
                  "| agent | checkpoint | seeds | per seed | mean | pooled 95 % CI | pushes "
                  "| Δ vs RL | Welch p (seeds) | permutation p (seeds) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for policy, entry in group.items():
            for checkpoint in CHECKPOINTS:
                a = entry[checkpoint]
                vs = a.get("versus_rl")
                lo, hi = a["success_ci"]
                per_seed = " / ".join(_pct(r) for r in a["success_per_seed"])
                delta = (f"{100 * vs['difference']:+.1f} | {p_value_text(vs['p_seeds'])} | "
                         f"{p_value_text(vs['p_permutation'])}") if vs else "– | – | –"
                lines.append(f"| {policy.upper()} | {checkpoint} | {a['seeds']} | {per_seed} "
                             f"| {_pct(a['success_rate'])} | [{_pct(lo)}, {_pct(hi)}] "
                             f"| {a['mean_pushes']:.2f} ± {a['std_pushes']:.2f} | {delta} |")
        lines += ["", "Validation curves (50 scenes): best epoch, epochs tied at the best score, final score, "
                  "std over the last half of training, training minutes.", "",
                  "| agent | seed | best (epoch) | epochs at best | final | std last half | minutes |",
                  "|---|---|---|---|---|---|---|"]
        for policy, entry in group.items():
            for seed, v in zip(entry["seeds"], entry["validation"], strict=True):
                lines.append(f"| {policy.upper()} | {seed} | {_pct(v['best_validation'])} ({v['best_epoch']}) | "
                             f"{v['epochs_at_best']} of {v['epochs']} | {_pct(v['final_validation'])} | "
                             f"{_pct(v['validation_std_last_half'])} | {v['train_minutes']:.1f} |")
        lines.append("")
    return "\n".join(lines)


def agreement_markdown(agreement: dict) -> str:
    if not agreement:
        return ""
    lines = ["## What the random pushes of the dataset led to", "",
             "Transitions binned by the angle error e between the push and the heuristic's direction in the state "
             "before it; the mean one-step reward under the sparse reward and under the shaped one.", ""]
    for scheme, table in agreement.items():
        lines += [f"**{scheme.upper()}**", "",
                  "| e | transitions | singulated % | fell % | sparse reward | shaped reward |",
                  "|---|---|---|---|---|---|"]
        edges = table["edges"]
        for b, n in enumerate(table["count"]):
            lines.append(f"| [{edges[b]:.2f}, {edges[b + 1]:.2f}{']' if b == len(edges) - 2 else ')'} | {n} | "
                         f"{_pct(table['singulated'][b])} | {_pct(table['fell'][b])} "
                         f"| {table['reward_sparse'][b]:+.3f} | {table['reward_shaped'][b]:+.3f} |")
        sparse_span = table["reward_sparse"][0] - table["reward_sparse"][-1]
        shaped_span = table["reward_shaped"][0] - table["reward_shaped"][-1]
        lines += ["", f"Along minus opposite: sparse {sparse_span:+.3f}, shaped {shaped_span:+.3f} "
                  f"(shaping adds {100 * (shaped_span / sparse_span - 1):+.0f} %).", ""]
    return "\n".join(lines)


DESCRIPTIONS = {
    "baseline": "The agents of the full `singlib reproduce` run: batch 128, 20 epochs, conventional target update "
                "(theta' <- 0.999 theta' + 0.001 theta).",
    "authors-target": "As the baseline, but the released code's target update (theta' <- 0.999 theta + 0.001 theta'): "
                      "the target networks are a one-step-lagged copy of the online ones.",
    "batch-32": "As the baseline, but the paper's batch 32 (4x the gradient steps of an epoch), still 20 epochs (the "
                "paper: 50; an epoch took 80-200 s with another agent training on the second core).",
    "critic-actor": "As the baseline, but the critic sees the actor's observation (standardised latent + edge "
                    "distances) instead of the exact full state: no privileged information.",
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--group", action="append", metavar="NAME=DIR")
    parser.add_argument("--rederive", action="store_true",
                        help="write --out's ablations.json and ablations.md again from its own counts (no evaluation)")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--dataset", help="the training dataset: adds what its random pushes led to, by agreement "
                                          "with ES and LES (singlib.dataset.outcomes_by_agreement)")
    parser.add_argument("--out", default="results/ablations")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.rederive:
        record = rederive(out / "ablations.json")
        atomic_write_json(out / "ablations.json", record, indent=1, sort_keys=False, digest=True)
        atomic_write_text(out / "ablations.md", markdown(record["groups"], DESCRIPTIONS)
                          + agreement_markdown(record["agreement"]), digest=True)
        seal(out)
        print(f"rewrote {out / 'ablations.json'} and ablations.md from their counts")
        return
    if not args.group:
        parser.error("--group NAME=DIR is required (or --rederive)")
    out.mkdir(parents=True, exist_ok=True)
    groups = {}
    for spec in args.group:
        name, sep, folder = spec.partition("=")
        if not sep or not Path(folder).is_dir():
            parser.error(f"--group wants NAME=DIR with an existing DIR, got {spec!r}")
        groups[name] = analyse_group(Path(folder), args.episodes, args.workers, out / name)
        print(f"{name}: {sum(len(e['seeds']) for e in groups[name].values())} runs")
    agreement = {}
    if args.dataset:
        dataset = load_dataset(args.dataset)
        agreement = {scheme: outcomes_by_agreement(dataset, scheme) for scheme in ("es", "les")}
    atomic_write_json(out / "ablations.json", {"episodes": args.episodes, "groups": groups, "agreement": agreement},
                      indent=1, sort_keys=False, digest=True)
    text = markdown(groups, DESCRIPTIONS) + agreement_markdown(agreement)
    atomic_write_text(out / "ablations.md", text, digest=True)
    for figure in save_figure(ablation_figure(groups, paper=PAPER), "ablations", out, formats=("png",)):
        write_digest(figure)
    seal(out)                  # the finished folder: one SHA256SUMS a folder in place of the sidecars
    print(text)


if __name__ == "__main__":
    main()
