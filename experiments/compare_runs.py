"""Do two full reproductions agree within seed noise? Their success rates policy by policy, and their stage times.

    python experiments/compare_runs.py results/paper RUN [--out FILE.md]

Each run is a ``singlib reproduce`` folder (its ``evaluations/`` and ``timings.json``). For every policy and
checkpoint (best, last) the table gives both runs' success (mean over seeds, with the per-seed rates), their
difference, Welch's t-test and the exact permutation test over training seeds (``singlib.evaluation.compare_success``).

"Within seed noise" is judged, for every learned policy and checkpoint, by two rules that must both hold:
the per-seed Welch test does not reject equality (p >= 0.05), and the difference of the means is at most twice the
standard error of a difference of two n-seed means, 2 s sqrt(2 / n), with s the per-seed standard deviation pooled
over every learned policy and checkpoint of both runs (one agent's spread from its seed is about the same whatever
its reward, and 3 seeds alone would give a very noisy s). A heuristic has one deterministic evaluation: its two
runs must give the same episodes (the same scenes, no learned part), which checks that the world did not change.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from singlib.evaluation import aggregate, compare_success
from singlib.files import atomic_write_text, read_json
from singlib.reproduce import load_evaluations, stage_number
from singlib.similarity import HEURISTICS


def pooled_seed_sd(groups: list[list[float]]) -> float:
    """The standard deviation of the per-seed rates pooled over groups (each group's own mean removed)."""
    groups = [np.asarray(g, float) for g in groups if len(g) > 1]
    dof = sum(len(g) - 1 for g in groups)
    return math.sqrt(sum(((g - g.mean()) ** 2).sum() for g in groups) / dof) if dof else math.nan


def compare(first: Path, second: Path) -> tuple[list[dict], bool, float]:
    """The rows of the table, whether every learned policy agrees within seed noise, and the pooled per-seed sd."""
    rows, agree = [], True
    runs = {checkpoint: (load_evaluations(first / "evaluations", checkpoint),
                         load_evaluations(second / "evaluations", checkpoint)) for checkpoint in ("best", "last")}
    sd = pooled_seed_sd([[r["success_rate"] for r in side[policy]] for pair in runs.values() for side in pair
                         for policy in side if policy not in HEURISTICS])
    for checkpoint, (a_runs, b_runs) in runs.items():
        for policy in a_runs:
            a, b = aggregate(a_runs[policy]), aggregate(b_runs[policy])
            test = compare_success(b, a)
            if policy in HEURISTICS:
                same = ([r["terminal"] for r in a_runs[policy][0]["records"]]
                        == [r["terminal"] for r in b_runs[policy][0]["records"]])
                verdict, bound = ("the same episodes" if same else "different episodes"), math.nan
                agree &= same
            else:
                bound = 2 * sd * math.sqrt(1 / a["seeds"] + 1 / b["seeds"])
                within = (not test["p_seeds"] < 0.05) and abs(test["difference"]) <= bound
                verdict = "within seed noise" if within else "outside seed noise"
                agree &= within
            rows.append({"policy": policy, "checkpoint": checkpoint, "first": a, "second": b, **test,
                         "bound": bound, "verdict": verdict})
    return rows, agree, sd


def markdown(rows: list[dict], first: Path, second: Path, agree: bool, sd: float,
             names: tuple[str, str] | None = None) -> str:
    def rate(agg):
        per = ", ".join(f"{100 * s:.1f}" for s in agg["success_per_seed"])
        return f"{100 * agg['success_rate']:.1f}" + (f" ({per})" if agg["seeds"] > 1 else "")

    first_name, second_name = names or (f"`{first.name}`", f"`{second.name}`")
    lines = [f"# {first_name} (first) against {second_name} (second)", "",
             "Within seed noise, for a learned policy and checkpoint: the per-seed Welch test does not reject "
             "equality (p >= 0.05) and the difference is at most 2 SE of a difference of two n-seed means, "
             "2 s sqrt(2 / n), s the per-seed standard deviation pooled over every learned policy and checkpoint of "
             "both runs. A heuristic must give the same episodes in both. "
             "(`python experiments/compare_runs.py FIRST SECOND`)", "",
             "| policy | checkpoint | first: success % (seeds) | second | second − first (points) | 2 SE of a "
             "difference | Welch p (seeds) | permutation p (seeds) | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        bound = "–" if math.isnan(r["bound"]) else f"{100 * r['bound']:.1f}"
        welch = "–" if math.isnan(r["p_seeds"]) else f"{r['p_seeds']:.2f}"
        lines.append(f"| {r['policy'].upper()} | {r['checkpoint']} | {rate(r['first'])} | {rate(r['second'])} | "
                     f"{100 * r['difference']:+.1f} | {bound} | {welch} | {r['p_permutation']:.2f} | {r['verdict']} |")
    lines += ["", f"Per-seed standard deviation pooled over every learned policy and checkpoint: {100 * sd:.1f} "
              "points.",
              "", f"**{'The runs agree within seed noise.' if agree else 'The runs do not agree within seed noise.'}**",
              "", "| stage | first (min) | second (min) | second / first |", "|---|---|---|---|"]
    times = [read_json(run / "timings.json", "stage timings") for run in (first, second)]
    for stage in sorted(dict.fromkeys([*times[0], *times[1]]), key=stage_number):
        a, b = times[0].get(stage, math.nan) / 60, times[1].get(stage, math.nan) / 60
        lines.append(f"| {stage} | {a:.1f} | {b:.1f} | {b / a:.2f} |")
    total = [sum(t.values()) / 60 for t in times]
    lines.append(f"| total | {total[0]:.1f} | {total[1]:.1f} | {total[1] / total[0]:.2f} |")
    lines += ["", "The stage times are wall minutes on the machine of each run; a machine's speed can change by up to "
              "2x between days, so the ratio of two runs' times is not the ratio of their code's speed "
              "(`benchmarks/bench_revisions.py` measures that, both revisions at once)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path)
    parser.add_argument("second", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="write the table here too (with its digest)")
    parser.add_argument("--names", nargs=2, default=None, metavar=("FIRST", "SECOND"),
                        help="what to call the two runs in the table (default: their folder names)")
    args = parser.parse_args(argv)
    rows, agree, sd = compare(args.first, args.second)
    text = markdown(rows, args.first, args.second, agree, sd, tuple(args.names) if args.names else None)
    print(text)
    if args.out is not None:
        atomic_write_text(args.out, text, digest=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
