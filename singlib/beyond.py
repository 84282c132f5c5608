"""Beyond the paper: which use of the heuristic makes a better agent? (``singlib reproduce --beyond``)

The paper uses ES and LES only to shape the reward, and on this dataset shaping does not help (results/paper). Two
other uses, on the same 100 000 random pushes and the same autoencoder as the run's own agents:

* **behaviour cloning** (BC-ES, BC-LES): the actor regressed onto the heuristic's action on every dataset state
  (``DDPGConfig.method = 'bc'``); no critic, no reward;
* **DDPG regularised toward the heuristic** (RL-BC-ES, RL-BC-LES): the actor loss -Q + lambda d(pi(o), a_h)^2 on the
  sparse reward (TD3+BC's form with the heuristic as the demonstrator; ``singlib.ddpg.imitation_distance``).
  lambda is chosen per heuristic on the validation scenes: every ``ReproductionConfig.imitation_weights`` is trained
  on the first seed, the one with the best validation success (ties: the smaller lambda) trains the other seeds.

Every agent trains with the run's schedule and seeds, picks its best epoch on the validation scenes like the paper's
agents, and is evaluated like them (best and last checkpoint, the same evaluation scenes). Everything goes to
``<run>/beyond/``, each step resuming where it stopped:

* ``agents/bc-es_seed<k>/``, ``agents/bc-les_seed<k>/``; ``agents/rl-bc-<h>_seed<k>_lambda<w>/`` (the sweep on the
  first seed, the chosen lambda on the others);
* ``sweep.json``: every lambda's validation score, and the lambda chosen;
* ``evaluations/<policy>_<seed index>[_last].json`` (the names of the run's own ``evaluations/``);
* ``results.json``, ``results.md``: the table beside the paper's agents, the paired tests against RL and the shaped
  agents, the decision similarity to ES and LES, the cost; ``timings.json``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from .agents import BEYOND_POLICIES, LEARNED_POLICIES, POLICY_LABELS
from .evaluation import aggregate, compare_methods, evaluation_pool, paired_runs
from .figures import beyond_success_figure, save_figure
from .files import atomic_write_json, atomic_write_text, read_json, write_digest
from .reproduce import ReproductionRun, evaluate_cached, evaluation_file, load_evaluations, timed, trained_seeds
from .similarity import HEURISTICS, similarity_analysis
from .stats import p_value_text
from .training import Member, train_many

CLONING = ("bc-es", "bc-les")
REGULARISED = {"rl-bc-es": "es", "rl-bc-les": "les"}
"""The DDPG+BC policies and the heuristic each is pulled toward."""
REFERENCES = LEARNED_POLICIES
"""The paper's agents every new agent is compared with (RL and the shaped RL-ES, RL-LES)."""


def beyond_folder(run: ReproductionRun) -> Path:
    return Path(run.out) / "beyond"


def sweep_members(seeds, weights) -> list[Member]:
    """The lambda sweep: every DDPG+BC policy on the first seed at every weight."""
    return [Member(policy, int(seeds[0]), float(w)) for policy in REGULARISED for w in weights]


def choose_weights(reports: list[dict], weights) -> dict:
    """{policy: lambda} with the best validation success of the sweep's reports (ties: the smaller lambda)."""
    chosen = {}
    for policy in REGULARISED:
        scored = [(r["best_validation"], -r["imitation_weight"]) for r in reports if r["policy"] == policy]
        if len(scored) != len(weights):
            raise ValueError(f"the sweep of {policy} has {len(scored)} agents for {len(weights)} weights")
        chosen[policy] = -max(scored)[1]
    return chosen


def final_members(seeds, chosen: dict) -> dict:
    """{policy: [Member per seed, in seed order]} of the agents evaluated: BC on every seed, DDPG+BC at its chosen
    lambda (the sweep's first-seed agent included)."""
    agents = {policy: [Member(policy, int(s)) for s in seeds] for policy in CLONING}
    agents |= {policy: [Member(policy, int(s), chosen[policy]) for s in seeds] for policy in REGULARISED}
    return agents


def _timed(timings: dict, key: str, path: Path, work):
    """Run one step of the stage, saying when it starts and ends; its time is added to ``path`` (kept on resume)."""
    print(f"[beyond] {key} ...", flush=True)
    start = time.perf_counter()
    result = timed(timings, key, lambda: atomic_write_json(path, timings, digest=True), work)
    print(f"[beyond] {key} done in {(time.perf_counter() - start) / 60:.1f} min", flush=True)
    return result


def run_beyond(run: ReproductionRun, command: str = "singlib reproduce --beyond") -> Path:
    """Train, evaluate and report the agents beyond the paper into ``<run.out>/beyond/`` (resumable); the run's
    paper stages must be done (its dataset, autoencoder and evaluations). Returns the path of results.md."""
    out = Path(run.out)
    data, autoencoder = out / "dataset", out / "autoencoder.pt"
    for path, what in ((data / "manifest.json", "dataset"), (autoencoder, "autoencoder")):
        if not path.is_file():
            raise FileNotFoundError(f"--beyond needs the run's {what} at {path}: run the paper's stages first "
                                    f"(`singlib reproduce --out {out}`)")
    folder = beyond_folder(run)
    agents_dir = folder / "agents"
    agents_dir.mkdir(parents=True, exist_ok=True)
    timings_path = folder / "timings.json"
    timings = read_json(timings_path, "beyond timings") if timings_path.exists() else {}
    seeds, weights = list(run.seeds), list(run.config.imitation_weights)
    common = {"workers": run.workers, "ddpg": run.ddpg, "device": run.device, "compile_step": run.compile_step,
              "validation_scenes": run.config.validation_scenes, "progress": run.progress}

    cloned = _timed(timings, "behaviour cloning", timings_path, lambda: train_many(
        data, autoencoder, agents_dir, members=[Member(p, s) for p in CLONING for s in seeds], **common))
    swept = _timed(timings, "DDPG+BC lambda sweep", timings_path, lambda: train_many(
        data, autoencoder, agents_dir, members=sweep_members(seeds, weights), **common))
    chosen = choose_weights(swept, weights)
    sweep = {"seed": seeds[0], "weights": weights, "chosen": chosen,
             "validation": [{k: r[k] for k in ("policy", "imitation_weight", "best_validation", "best_epoch",
                                               "last_validation")} for r in swept]}
    atomic_write_json(folder / "sweep.json", sweep, digest=True)
    agents = final_members(seeds, chosen)
    swept_members = set(sweep_members(seeds, weights))
    rest = [m for p in REGULARISED for m in agents[p] if m not in swept_members]
    regularised = _timed(timings, "DDPG+BC other seeds", timings_path, lambda: train_many(
        data, autoencoder, agents_dir, members=rest, **common) if rest else [])
    reports = {Path(r["folder"]).name: r for r in [*cloned, *swept, *regularised]}

    evaluations = folder / "evaluations"
    evaluations.mkdir(exist_ok=True)

    def evaluate_all():
        best, last = {}, {}
        with evaluation_pool(run.workers) as pool:
            for policy, members in agents.items():
                runs = [agents_dir / m.folder_name() for m in members]
                best[policy] = [evaluate_cached(evaluation_file(evaluations, policy, k), policy, run,
                                                r / "actor.pt", pool=pool) for k, r in enumerate(runs)]
                last[policy] = [evaluate_cached(evaluation_file(evaluations, policy, k, "last"), policy, run,
                                                r / "actor_last.pt", pool=pool) for k, r in enumerate(runs)]
        return best, last

    best, last = _timed(timings, "evaluate", timings_path, evaluate_all)
    paper_best = load_evaluations(out / "evaluations", "best")
    paper_last = load_evaluations(out / "evaluations", "last")
    results = beyond_results(best, last, paper_best, paper_last,
                             {p: [reports[m.folder_name()] for m in ms] for p, ms in agents.items()}, chosen, sweep)
    return save_beyond_results(results, folder, command)


def save_beyond_results(results: dict, folder: Path, command: str) -> Path:
    """``beyond_results``'s dict, with the command that made it, as folder/results.json, results.md and the success
    figure; returns the path of results.md."""
    results["command"] = command
    atomic_write_json(folder / "results.json", results, digest=True)
    path = folder / "results.md"
    atomic_write_text(path, results_markdown(results), digest=True)
    save_success_figure(results, folder)
    return path


def write_beyond_records(folder: Path, paper: Path, command: str = "singlib reproduce --beyond") -> Path:
    """A finished ``--beyond`` stage's results.json, results.md and success figure written again from its
    evaluations, sweep.json and the agents' report.json alone (no training, no episodes): after seeds were added
    (``experiments/more_seeds.py``) or a statistic changed. ``folder``: the stage's folder (``<run>/beyond``,
    ``results/beyond``); ``paper``: the run whose agents it is compared with (``<run>``, ``results/paper``).
    Returns the path of results.md."""
    folder, out = Path(folder), Path(paper)
    sweep = read_json(folder / "sweep.json", "lambda sweep")
    best = load_evaluations(folder / "evaluations", "best", BEYOND_POLICIES)
    last = load_evaluations(folder / "evaluations", "last", BEYOND_POLICIES)
    reports = {}
    for policy, runs in best.items():
        weight = sweep["chosen"].get(policy)
        members = [Member(policy, seed, weight) for seed in trained_seeds(runs)]
        reports[policy] = [read_json(folder / "agents" / m.folder_name() / "report.json", "agent report")
                           for m in members]
    results = beyond_results(best, last, load_evaluations(out / "evaluations", "best"),
                             load_evaluations(out / "evaluations", "last", LEARNED_POLICIES), reports,
                             sweep["chosen"], sweep)
    return save_beyond_results(results, folder, command)


def save_success_figure(results: dict, folder: Path) -> list[Path]:
    """folder/success.png and .pdf (``figures.beyond_success_figure`` of ``beyond_results``'s dict), with digests."""
    figure = beyond_success_figure(results)
    paths = save_figure(figure, "success", folder)
    plt.close(figure)
    for written in paths:
        write_digest(written)
    return paths


def paired_tests(new: dict, reference: dict) -> list[dict]:
    """Each new policy against each reference policy: the seed-level comparison of the methods over every seed of
    each (``compare_methods``: difference with its two-level bootstrap interval, Welch's and the permutation test
    over seeds, the probability of improvement; the answer to "does this method train better agents?") and, as
    detail about these very agents, McNemar's test on the (scene, seed) pairs, seed k of one with seed k of the
    other for the first k = min(seeds) of each (``scene_pairs``, with its ``seeds``)."""
    rows = []
    for policy, runs in new.items():
        for ref in REFERENCES:
            if ref not in reference:
                continue
            pairs = paired_runs(runs, reference[ref], policy, ref)
            rows.append({"policy": policy, "reference": ref, **compare_methods(runs, reference[ref]),
                         "scene_pairs": pairs})
    return rows


def beyond_results(best: dict, last: dict, paper_best: dict, paper_last: dict, reports: dict, chosen: dict,
                   sweep: dict) -> dict:
    """The numbers of results.json: aggregates (best and last) of the new and the paper's policies, the paired
    tests, the decision similarity, the lambdas and the training cost."""
    similarity, _ = similarity_analysis({**paper_best, **best}, policies=(*LEARNED_POLICIES, *BEYOND_POLICIES))
    cost = {}
    for policy, rs in reports.items():
        epochs = sum(r["epochs"] for r in rs)
        cost[policy] = {"agents": len(rs), "minutes_per_agent": float(np.mean([r["seconds"] for r in rs]) / 60),
                        "seconds_per_agent_epoch": float(sum(r["seconds"] for r in rs) / epochs)}
    return {
        "aggregates": {p: aggregate(runs) for p, runs in {**paper_best, **best}.items()},
        "aggregates_last": {p: aggregate(runs) for p, runs in {**paper_last, **last}.items()},
        "paired_best": paired_tests(best, paper_best), "paired_last": paired_tests(last, paper_last),
        "similarity": similarity["per_push"],
        "chosen_weights": chosen, "sweep": sweep, "cost": cost,
        "best_epochs": {p: [r["best_epoch"] for r in rs] for p, rs in reports.items()},
        "episodes": next(iter(best.values()))[0]["episodes"] if best else 0,
    }


def _row(policy: str, agg: dict) -> str:
    lo, hi = agg["success_ci"]
    seeds = (" (seeds: " + ", ".join(f"{100 * s:.1f}" for s in agg["success_per_seed"]) + ")"
             if agg["seeds"] > 1 else "")
    pushes = "–" if math.isnan(agg["mean_pushes"]) else f"{agg['mean_pushes']:.2f} ± {agg['std_pushes']:.2f}"
    return (f"| {POLICY_LABELS[policy]} | {100 * agg['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"
            f"{seeds} | {pushes} | {100 * agg['fell_rate']:.1f} |")


def _table(aggregates: dict) -> list[str]:
    order = [*HEURISTICS, *LEARNED_POLICIES, *BEYOND_POLICIES]
    return ["| policy | success % [95 % CI] (per seed) | pushes (mean ± sd, successes) | fell % |",
            "|---|---|---|---|", *(_row(p, aggregates[p]) for p in order if p in aggregates)]


def _paired(rows: list[dict]) -> list[str]:
    lines = ["| new agent | against | seeds | difference (points) [95 % CI over seeds] | Welch p over seeds "
             "| P(improvement) | McNemar p over (scene, seed) pairs: these agents only |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["ci"]
        lines.append(f"| {POLICY_LABELS[r['policy']]} | {POLICY_LABELS[r['reference']]} | "
                     f"{r['seeds_a']} vs {r['seeds_b']} | "
                     f"{100 * r['difference']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] | {p_value_text(r['p_seeds'])} "
                     f"| {r['probability_of_improvement']:.2f} | {p_value_text(r['scene_pairs']['p'])} |")
    return lines


def results_markdown(results: dict) -> str:
    """results.md of the beyond stage, from ``beyond_results``'s dict."""
    sweep = results["sweep"]
    lines = ["# Beyond the paper: which use of the heuristic makes a better agent?", "",
             f"Command: `{results.get('command', 'singlib reproduce --beyond')}`. {results['episodes']} evaluation "
             "scenes, the same for every policy; every agent picked its best epoch on the validation scenes (disjoint "
             "from the evaluation scenes). BC: the actor regressed onto the heuristic's action; RL+BC: DDPG on the "
             "sparse reward with the actor loss −Q + λ d(π(o), a_h)² (the angle compared on the circle).", "",
             "## Success, best checkpoint", "", *_table(results["aggregates"]), "",
             "## Success, last epoch", "", *_table(results["aggregates_last"]), "",
             f"## λ of RL+BC, chosen on the validation scenes (seed {sweep['seed']})", "",
             "| agent | λ | best validation success | at epoch | last epoch's validation |", "|---|---|---|---|---|"]
    for r in sweep["validation"]:
        mark = " (chosen)" if results["chosen_weights"][r["policy"]] == r["imitation_weight"] else ""
        lines.append(f"| {POLICY_LABELS[r['policy']]} | {r['imitation_weight']:g}{mark} | "
                     f"{100 * r['best_validation']:.1f} | {r['best_epoch']} | {100 * r['last_validation']:.1f} |")
    lines += ["", "## Against the paper's agents: does the method train better agents?", "",
              "The training seed is the unit (docs/evidence.md): the difference of the mean success over seeds with "
              "its 95 % interval from a two-level bootstrap (seeds, then scenes), Welch's t-test on the per-seed "
              "rates, and the probability that a seed of the new method beats a seed of the other (Agarwal et al. "
              "2021). McNemar's test on the (scene, seed) pairs, last column, is about these very agents: it "
              "ignores how far another training seed would move them, so it is not an answer about the method.", "",
              "Best checkpoints:", "", *_paired(results["paired_best"]), "", "Last epochs:", "",
              *_paired(results["paired_last"]), "",
              "## Decision similarity to the heuristics (every push of the best checkpoints)", "",
              "e = (1 − cos Δθ)/2 between the agent's push direction and the heuristic's on the same state.", "",
              "| policy | mean e vs ES | mean e vs LES | fraction e < 0.2 vs ES | vs LES |", "|---|---|---|---|---|"]
    sim = results["similarity"]
    for policy in (*LEARNED_POLICIES, *BEYOND_POLICIES):
        es, les = sim.get(f"{policy}_vs_es"), sim.get(f"{policy}_vs_les")
        if es and les and es["n"]:
            lines.append(f"| {POLICY_LABELS[policy]} | {es['mean']:.3f} | {les['mean']:.3f} | "
                         f"{es['fraction_below']:.2f} | {les['fraction_below']:.2f} |")
    lines += ["", "## Cost", "", "| agents | trained | minutes an agent | seconds an agent-epoch |",
              "|---|---|---|---|"]
    for policy, c in results["cost"].items():
        lines.append(f"| {POLICY_LABELS[policy]} | {c['agents']} | {c['minutes_per_agent']:.1f} | "
                     f"{c['seconds_per_agent_epoch']:.1f} |")
    lines += ["", "An agent's time is its share of the batched training steps plus its own validation (log.csv's "
              "seconds); the sweep's other λ are trained but not counted here."]
    return "\n".join(lines) + "\n"
