"""Which policy survives a changed world? Every policy on every shifted world of ``singlib.shifts``.

    OMP_NUM_THREADS=1 python experiments/shift_study.py --out results/shift [--agents RUN/agents] [--episodes 200]
        [--policies random es les rl rl-es rl-les] [--shifts obstacles flips ...] [--workers 1]

Every (agent, world) pair is one cell: ``singlib.evaluation.evaluate`` on the same evaluation scenes (the same
seed, so within a world every policy meets the same scenes and, under a sensing error, the same corruption). The
worlds are the paper's and each shift at each of its study levels (``Shift.levels``). A cell is written to
``<out>/evaluations/<agent>/<world>.json`` with its digest as soon as it is done, and a cell already there is
skipped, so an interrupted study resumes with the same command. Once every cell asked for is there (or with
``--report``), the tables ``results.md`` and ``results.json`` (success with intervals, the heuristics' paired
leads, each learned policy's drop seed by seed) and the figures ``shift.png`` (success against each
shift's level) and ``shift-grid.png`` (every policy in every world), each with its PDF, are written from all the
cells in the folder, and the folder is sealed (``singlib.files.seal``: one ``SHA256SUMS`` a folder in place of the
cells' sidecars; a resumed study reads the sealed cells and writes its new ones with sidecars until it seals again).

Learned agents: ``--agents DIR [DIR ...]`` takes the folders ``<policy>_seed<k>/actor.pt`` that ``singlib
reproduce`` writes (``<run>/agents``, and ``<run>/beyond/agents`` for the agents beyond the paper, where a DDPG+BC
agent's folder ends in ``_lambda<w>`` and only the lambda its ``sweep.json`` chose is taken), every seed found;
without it, or for a paper policy with no actor there, the shipped seed-0 actor (``singlib/models/``) is used; a
policy beyond the paper with no actor is left out. Each cell records the model's file, digest and source; a cell
made with another model than the one found now (e.g. the shipped actor, then a fresh run's) is run again.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")        # before numpy and torch start their thread pools

import numpy as np
from singlib.agents import (LEARNED_POLICIES, POLICY_LABELS, POLICY_NAMES, TRAINED_POLICIES, parse_run_name,
                            shipped_model)
from singlib.config import REPRODUCTION
from singlib.evaluation import evaluate, evaluation_pool
from singlib.stats import mcnemar_test, p_value_text, paired_success_test, scene_test, wilson_interval
from singlib.figures import save_figure, shift_figure, shift_grid_figure
from singlib.files import atomic_write_json, atomic_write_text, file_digest, read_json, seal, write_digest
from singlib.shifts import PAPER_WORLD, SHIFTS, shift_label, shifted_config, study_worlds

RECORD_KEYS = ("scene_seed", "pushes", "terminal")
"""What a cell keeps of every episode (enough for paired comparisons; the actions are left out to keep it small)."""
REGENERATE = "delete it and run experiments/shift_study.py again"


def chosen_weights(agents_dir: Path) -> dict:
    """{policy: lambda} that the beyond stage's sweep chose (``<agents_dir>/../sweep.json``), or {} without one."""
    sweep = agents_dir.parent / "sweep.json"
    return read_json(sweep, "lambda sweep", REGENERATE)["chosen"] if sweep.is_file() else {}


def find_agents(policies, agents_dirs=()) -> list[dict]:
    """Every agent to evaluate: {name, policy, seed, model (path or None), source}. Heuristic policies need no
    model; a trained policy takes every ``<policy>_seed<k>[_lambda<chosen>]/actor.pt`` of the agents_dirs, else
    (the paper's three only) the shipped actor."""
    found = []
    for policy in policies:
        if policy not in TRAINED_POLICIES:
            found.append({"name": policy, "policy": policy, "seed": None, "model": None, "source": "none"})
            continue
        runs = []
        for agents_dir in agents_dirs or ():
            chosen = chosen_weights(agents_dir).get(policy)
            for actor in sorted(agents_dir.glob(f"{policy}_seed*/actor.pt")):
                name, seed = parse_run_name(actor.parent.name)
                lambda_part = actor.parent.name.partition("_lambda")[2]
                if name != policy or (lambda_part and (chosen is None or float(lambda_part) != chosen)):
                    continue
                runs.append({"name": actor.parent.name, "policy": policy, "seed": seed, "model": actor,
                             "source": "agents"})
        if not runs and policy in LEARNED_POLICIES:   # the shipped actor: seed 0 of the paper-schedule run
            runs = [{"name": f"{policy}_seed0", "policy": policy, "seed": 0, "model": shipped_model(policy),
                     "source": "shipped"}]
        found.extend(runs)
    return found


def cell_done(out: Path, agent: dict, world: str) -> bool:
    """Whether the cell is there and was made with this agent's model (by digest)."""
    path = cell_path(out, agent, world)
    if not path.exists():
        return False
    recorded = read_json(path, "shift-study cell", REGENERATE).get("model", {})
    return agent["model"] is None or recorded.get("digest") == file_digest(agent["model"])


def worlds(shift_names) -> list[tuple[str, list[str]]]:
    """(world name, shift specs) of the paper's world and every study level of the shifts asked for."""
    out = [(PAPER_WORLD, [])]
    for name in shift_names:
        shift = SHIFTS[name]
        out += [(shift_label(shift, level), [shift_label(shift, level)]) for level in shift.levels]
    return out


def cell_path(out: Path, agent: dict, world: str) -> Path:
    return out / "evaluations" / agent["name"] / f"{world}.json"


def model_record(agent: dict) -> dict:
    """Which model an agent's cells used: the file (relative to the package for a shipped one), digest, source."""
    if agent["model"] is None:
        return {"source": "none"}
    path = Path(agent["model"])
    shown = f"singlib/models/{path.name}" if agent["source"] == "shipped" else str(path)
    return {"source": agent["source"], "file": shown, "digest": file_digest(path), "seed": agent["seed"]}


def run_cell(agent: dict, world: str, specs: list[str], episodes: int, seed: int, pool=None) -> dict:
    """Evaluate one agent in one world (on the study's worker pool, else in this process); the results without
    the bulky parts of the records."""
    results = evaluate(agent["policy"], episodes=episodes, seed=seed, workers=1, pool=pool,
                       config=shifted_config(specs), model=str(agent["model"]) if agent["model"] else None,
                       progress=False)
    results["records"] = [{k: r[k] for k in RECORD_KEYS} for r in results["records"]]
    results.pop("model", None)
    return {**results, "agent": agent["name"], "world": world, "shifts": specs, "model": model_record(agent)}


def load_cells(out: Path) -> list[dict]:
    """Every cell written in out, checked against its digest (a corrupt one stops the report, naming it)."""
    return [read_json(path, "shift-study cell", REGENERATE)
            for path in sorted((out / "evaluations").glob("*/*.json"))]


def summary_rows(cells: list[dict]) -> list[dict]:
    """One row per (policy, world): the episodes of every seed pooled, with a Wilson interval, and each agent's
    (seed's) own success rate in ``per_agent``."""
    rows = {}
    for cell in sorted(cells, key=lambda c: c["agent"]):
        key = (cell["policy"], cell["world"])
        row = rows.setdefault(key, {"policy": cell["policy"], "world": cell["world"], "shifts": cell["shifts"],
                                    "successes": 0, "episodes": 0, "fell": 0, "agents": [], "models": [],
                                    "per_agent": []})
        row["successes"] += cell["terminal_counts"]["singulated"]
        row["fell"] += cell["terminal_counts"]["fell"]
        row["episodes"] += cell["episodes"]
        row["agents"].append(cell["agent"])
        row["models"].append(cell["model"])
        row["per_agent"].append({"agent": cell["agent"], "success_rate": cell["success_rate"]})
    for row in rows.values():
        row["success_rate"] = row["successes"] / row["episodes"]
        row["success_ci"] = list(wilson_interval(row["successes"], row["episodes"]))
        row["fell_rate"] = row["fell"] / row["episodes"]
        if row["shifts"]:
            shift = SHIFTS[row["shifts"][0].partition("=")[0]]
            row["shift"], row["level"] = shift.name, float(row["shifts"][0].partition("=")[2])
        else:
            row["shift"], row["level"] = None, None
    return list(rows.values())


def seed_drops(rows: list[dict]) -> list[dict]:
    """Each learned policy's loss of success from the paper's world to each shifted world, seed by seed.

    A seed's drop is its own success rate in the paper's world minus its rate in the shifted world (fractions;
    > 0: it lost). ``drop`` is the mean over the seeds, ``low`` and ``high`` the smallest and largest seed's: with
    several seeds their spread is the training-seed noise that a pooled Wilson interval leaves out. rows:
    ``summary_rows``'s; a policy without a paper-world row, or a seed not measured there, is left out."""
    in_paper = {r["policy"]: {a["agent"]: a["success_rate"] for a in r["per_agent"]}
                for r in rows if r["world"] == PAPER_WORLD}
    drops = []
    for row in rows:
        if row["world"] == PAPER_WORLD or row["policy"] not in TRAINED_POLICIES or row["policy"] not in in_paper:
            continue
        paper = in_paper[row["policy"]]
        per_agent = [{"agent": a["agent"], "drop": paper[a["agent"]] - a["success_rate"]}
                     for a in row["per_agent"] if a["agent"] in paper]
        if per_agent:
            values = [a["drop"] for a in per_agent]
            drops.append({"policy": row["policy"], "world": row["world"], "drop": float(np.mean(values)),
                          "low": min(values), "high": max(values), "per_agent": per_agent})
    return drops


HEURISTICS = ("es", "les")


def outcomes(cell: dict) -> dict:
    """{scene seed: whether the target was singulated} of a cell's episodes."""
    return {r["scene_seed"]: r["terminal"] == "singulated" for r in cell["records"]}


def paired_rows(cells: list[dict]) -> list[dict]:
    """A heuristic against a learned policy on the same scenes of a world, the policy's seeds pooled.

    Every (scene, seed) is a pair of outcomes: the heuristic's on that scene and that seed's agent's. The row holds
    the difference of success rates (heuristic - policy), the discordant pairs (only the heuristic, only the agent
    singulated), the exact McNemar p-value of those pooled pairs (``p_value``), the pairs counted (``scenes``:
    scenes x seeds), and each seed's own difference (``per_agent``). With several seeds the pooled pairs repeat the
    heuristic's one outcome on a scene once per seed, so ``p_scenes`` tests at the level of the scene instead
    (``singlib.stats.scene_test`` on the heuristic's success minus the policy's mean over its seeds, scene by
    scene): the p the tables show. An agent whose scenes are not the heuristic's is left out."""
    by_world = {}
    for cell in cells:
        by_world.setdefault(cell["world"], []).append(cell)
    rows = []
    for world, group in by_world.items():
        learned = {}
        for cell in sorted(group, key=lambda c: c["agent"]):
            if cell["policy"] in TRAINED_POLICIES:
                learned.setdefault(cell["policy"], []).append(cell)
        for heuristic in [c for c in group if c["policy"] in HEURISTICS]:
            h = outcomes(heuristic)
            for policy, agent_cells in learned.items():
                only_heuristic = only_agent = pairs = 0
                per_agent, agent_outcomes = [], []
                for agent_cell in agent_cells:
                    a = outcomes(agent_cell)
                    if a.keys() != h.keys():
                        continue
                    test = paired_success_test([h[s] for s in h], [a[s] for s in h])
                    only_heuristic, only_agent = only_heuristic + test["only_a"], only_agent + test["only_b"]
                    pairs += test["pairs"]
                    per_agent.append({"agent": agent_cell["agent"], "difference": test["difference"]})
                    agent_outcomes.append([a[s] for s in h])
                if not per_agent:
                    continue
                per_scene = np.array([h[s] for s in h], float) - np.mean(agent_outcomes, axis=0)
                rows.append({"world": world, "heuristic": heuristic["policy"], "policy": policy,
                             "agents": [p["agent"] for p in per_agent],
                             "difference": (only_heuristic - only_agent) / pairs, "only_heuristic": only_heuristic,
                             "only_agent": only_agent, "p_value": mcnemar_test(only_heuristic, only_agent),
                             "p_scenes": scene_test(per_scene) if len(per_scene) > 1 else math.nan,
                             "scenes": pairs, "per_agent": per_agent})
    return rows


def results_markdown(rows: list[dict], command: str, pairs: list[dict] = (), drops: list[dict] = ()) -> str:
    """The tables: success % [95 % CI] with a line per world and a column per policy; then, for each heuristic,
    its paired lead over each learned policy in each world; then each learned policy's drop from the paper's world
    over its seeds (``seed_drops``)."""
    policies = [p for p in POLICY_NAMES if any(r["policy"] == p for r in rows)]
    world_order = study_worlds()
    seen = {r["world"] for r in rows}
    table = {(r["policy"], r["world"]): r for r in rows}
    seeds = {p: max(len(r["agents"]) for r in rows if r["policy"] == p) for p in policies}
    lines = ["# Which policy survives a changed world?", "",
             "Success % [95 % Wilson interval] on the same evaluation scenes for every policy in a world "
             "(a learned policy's seeds pooled: its column heading gives how many); `singlib config` and "
             "environment.md, \"Shifted worlds\", define each shift. A missing cell was not run.", "",
             "| world | " + " | ".join(POLICY_LABELS[p] + (f" ({seeds[p]} seeds)" if seeds[p] > 1 else "")
                                      for p in policies) + " |",
             "|---|" + "---|" * len(policies)]
    for world in [w for w in world_order if w in seen]:
        cells = []
        for policy in policies:
            row = table.get((policy, world))
            if row is None:
                cells.append("–")
                continue
            lo, hi = row["success_ci"]
            cells.append(f"{100 * row['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]")
        lines.append(f"| {world} | " + " | ".join(cells) + " |")
    paired = {(q["world"], q["heuristic"], q["policy"]): q for q in pairs}
    for heuristic in HEURISTICS:
        opponents = [p for p in policies if any(k[1:] == (heuristic, p) for k in paired)]
        if not opponents:
            continue
        lines += ["", f"{POLICY_LABELS[heuristic]} − learned policy on the same scenes (paired, the policy's seeds "
                  "pooled): the difference of success rates in points and p, a paired t-test over the scenes of the "
                  "heuristic's success minus the policy's mean success over its seeds (with one seed, close to "
                  "McNemar's test; results.json also has McNemar's exact p of the pooled (scene, seed) pairs).", "",
                  "| world | " + " | ".join(f"{POLICY_LABELS[heuristic]} − {POLICY_LABELS[p]}" for p in opponents)
                  + " |",
                  "|---|" + "---|" * len(opponents)]
        for world in [w for w in world_order if any((w, heuristic, p) in paired for p in opponents)]:
            cells = [f"{100 * q['difference']:+.1f} (p {p_value_text(q['p_scenes'])})"
                     if (q := paired.get((world, heuristic, p))) else "–" for p in opponents]
            lines.append(f"| {world} | " + " | ".join(cells) + " |")
    by_drop = {(d["world"], d["policy"]): d for d in drops}
    dropping = [p for p in policies if any(k[1] == p for k in by_drop)]
    if dropping:
        lines += ["", "Each learned policy's drop from its success in the paper's world, in points (> 0: it lost "
                  "success): with several seeds, the mean of each seed's own drop [the smallest, the largest], the "
                  "spread the training seeds give (a scene shift's drop also compares two sets of scenes).", "",
                  "| world | " + " | ".join(POLICY_LABELS[p] for p in dropping) + " |",
                  "|---|" + "---|" * len(dropping)]
        for world in [w for w in world_order if any((w, p) in by_drop for p in dropping)]:
            cells = []
            for policy in dropping:
                d = by_drop.get((world, policy))
                if d is None:
                    cells.append("–")
                elif len(d["per_agent"]) > 1:
                    cells.append(f"{100 * d['drop']:+.1f} [{100 * d['low']:+.1f}, {100 * d['high']:+.1f}]")
                else:
                    cells.append(f"{100 * d['drop']:+.1f}")
            lines.append(f"| {world} | " + " | ".join(cells) + " |")
    models = {}
    for row in rows:
        for model in row["models"]:
            if model.get("file"):
                models[model["file"]] = model
    per_cell = sorted({r["episodes"] // len(r["agents"]) for r in rows})
    lines += ["", "Episodes per cell: " + ", ".join(str(n) for n in per_cell) + ".",
              "", "Models used:", ""]
    lines += [f"* `{m['file']}` ({m['source']}, seed {m['seed']}, sha256 prefix {m['digest']})"
              for m in sorted(models.values(), key=lambda m: m["file"])]
    lines += ["", f"Written by `{command}` from the cells in `evaluations/` (each records its world, agent, model, "
              "seconds and every episode's scene seed, pushes and ending)."]
    return "\n".join(lines) + "\n"


def write_report(out: Path, command: str) -> Path:
    cells = load_cells(out)
    rows, pairs = summary_rows(cells), paired_rows(cells)
    if not rows:
        raise SystemExit(f"shift_study: no cells in {out / 'evaluations'} yet")
    drops = seed_drops(rows)
    atomic_write_json(out / "results.json", {"rows": rows, "pairs": pairs, "drops": drops, "command": command},
                      digest=True)
    if any(row["shift"] for row in rows):
        figures = save_figure(shift_figure(rows), "shift", out)
        figures += save_figure(shift_grid_figure(rows), "shift-grid", out)
        for path in figures:
            write_digest(path)
    return atomic_write_text(out / "results.md", results_markdown(rows, command, pairs, drops), digest=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/shift", help="the study's folder (default: %(default)s)")
    parser.add_argument("--agents", type=Path, nargs="+", default=[],
                        help="folders of <policy>_seed<k>/actor.pt, e.g. RUN/agents RUN/beyond/agents (default: the "
                             "shipped seed-0 actors)")
    parser.add_argument("--episodes", type=int, default=REPRODUCTION.episodes,
                        help="scenes per cell (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=REPRODUCTION.evaluation_seed,
                        help="the evaluation scenes' seed (default: %(default)s)")
    parser.add_argument("--policies", nargs="+", default=list(POLICY_NAMES), choices=POLICY_NAMES,
                        help="(default: all)")
    parser.add_argument("--shifts", nargs="*", default=list(SHIFTS), choices=tuple(SHIFTS),
                        help="(default: all; none: the paper's world only)")
    parser.add_argument("--workers", type=int, default=1,
                        help="worker processes, one pool for the whole study (default: %(default)s)")
    parser.add_argument("--report", action="store_true", help="only write the tables and figure from the cells")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        print("shift_study: --episodes and --workers must be at least 1", file=sys.stderr)
        return 2
    for folder in args.agents:
        if not folder.is_dir():
            print(f"shift_study: --agents {folder} is not a folder", file=sys.stderr)
            return 2
    out = Path(args.out)
    command = "python experiments/shift_study.py " + " ".join(sys.argv[1:] if argv is None else argv)
    if not args.report:
        agents, plan = find_agents(args.policies, args.agents), worlds(args.shifts)
        todo = [(w, s, a) for w, s in plan for a in agents if not cell_done(out, a, w)]
        print(f"shift_study: {len(plan)} worlds x {len(agents)} agents, {len(todo)} cells to run", flush=True)
        began = time.perf_counter()
        with evaluation_pool(args.workers) as pool:        # one pool for every cell
            for i, (world, specs, agent) in enumerate(todo, 1):
                start = time.perf_counter()
                cell = run_cell(agent, world, specs, args.episodes, args.seed, pool)
                if cell["episodes"] != args.episodes:
                    raise AssertionError("a cell must hold every episode")
                atomic_write_json(cell_path(out, agent, world), cell, digest=True)
                now = time.perf_counter()
                left = (now - began) / i * (len(todo) - i) / 60
                print(f"[{i}/{len(todo)}] {agent['name']:>22} {world:<18} success "
                      f"{100 * cell['success_rate']:5.1f} % ({now - start:.0f} s; about {left:.0f} min to go)",
                      flush=True)
    print(f"wrote {write_report(out, command)}")
    seal(out)              # the finished study: one SHA256SUMS a folder in place of the cells' sidecars
    return 0


if __name__ == "__main__":
    sys.exit(main())
