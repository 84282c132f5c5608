"""The policies that need no trained model (random, ES, LES) on the 2D evaluation's scenes, played in the 3D twin.

    OMP_NUM_THREADS=1 python experiments/twin_evaluation.py [--policies random es les] [--episodes 200] \
        [--out results/twin/evaluations] [--against results/paper/evaluations]

Needs PyBullet (``pip install "singlib[twin]"``). Each policy plays one episode on each of the first --episodes
evaluation scenes (``singlib.rollout.scene_seeds("evaluation", n, 1)``, the scenes of every 2D evaluation) in
``singlib/Singulation3D-v0``, with ``singlib.rollout.run_episode``: the random policy reseeded by the scene (so it
pushes as it did in 2D until the worlds part), ES and LES reading the twin's camera. Writes
``OUT/<policy>.json`` (with its digest) in the form of ``singlib evaluate``'s results (the summary of
``singlib.evaluation.summarize`` and one record per episode: scene seed, pushes, ending, actions, rewards), plus the
twin's config, the wall and CPU seconds, and, where the 2D evaluation of the same policy on the same scenes is
committed (--against), the paired comparison with it (``singlib.evaluation.paired_runs``: success 3D - 2D and the
exact McNemar test over scenes). A policy whose file is there for the same arguments is not played again (one
policy is a few minutes on one core).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from singlib.config import REPRODUCTION, SingulationConfig
from singlib.evaluation import load_results, paired_runs, save_results, summarize
from singlib.files import check_writable, plain
from singlib.policies import HEURISTIC_POLICIES, HeuristicPolicy, RandomPolicy
from singlib.rollout import run_episode, scene_seeds

try:
    from singlib.twin import Singulation3DEnv, TwinConfig
except ImportError as error:          # one line: the extra is missing
    sys.exit(f"twin_evaluation: {error}")

FORMAT = "singlib.twin_evaluation/1"


def make(name: str, config: SingulationConfig):
    """The policy of that name (random, es, les)."""
    return RandomPolicy() if name == "random" else HeuristicPolicy(local=name == "les", config=config)


def identity(name: str, episodes: int, config: SingulationConfig, twin: TwinConfig) -> dict:
    """What a kept result must match to be reused."""
    return plain({"format": FORMAT, "policy": name, "episodes": episodes, "seed": REPRODUCTION.evaluation_seed,
                  "config": config.to_dict(), "twin_config": twin.to_dict()})


def evaluate_in_twin(name: str, episodes: int, config: SingulationConfig, twin: TwinConfig) -> dict:
    """One episode of the policy on each of the first ``episodes`` evaluation scenes in the twin: its results."""
    env = Singulation3DEnv(config, twin=twin)
    policy = make(name, config)
    seeds = scene_seeds("evaluation", episodes, REPRODUCTION.evaluation_seed)
    wall, cpu = time.perf_counter(), time.process_time()
    records = []
    for i, seed in enumerate(seeds):
        records.append(run_episode(env, policy, seed, record_heuristics=False))
        if (i + 1) % 50 == 0:
            print(f"  {name}: {i + 1}/{episodes} episodes, {time.perf_counter() - wall:.0f} s", flush=True)
    env.close()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    pushes = sum(r["pushes"] for r in records)
    return {**identity(name, episodes, config, twin), "world": "3D twin (singlib/Singulation3D-v0)",
            "scene_set": "evaluation", **summarize(records), "pushes": pushes, "seconds": wall, "cpu_seconds": cpu,
            "seconds_per_push": wall / pushes, "cpu_seconds_per_push": cpu / pushes, "records": records}


def against_2d(results: dict, folder: Path) -> dict | None:
    """The paired comparison with the committed 2D evaluation of the same policy, None where there is none."""
    path = folder / f"{results['policy']}.json"
    if not path.exists():
        return None
    flat = load_results(path)
    n = results["episodes"]
    if flat["episodes"] < n or flat.get("seed") != results["seed"]:
        return None
    flat_first = {**flat, "records": flat["records"][:n]}
    test = paired_runs([results], [flat_first], "3D twin", "2D world")
    return {"file": path.as_posix(), "success_rate_2d": summarize(flat_first["records"])["success_rate"], **test}


def doc_numbers(folder: Path) -> set[str]:
    """The numbers environment.md's "3D twin" section may quote from the evaluations in ``folder``, as it formats
    them: success rates (3D, 2D and their difference) as percentages with one decimal, the discordant scenes, the
    McNemar p with three decimals, the episodes and pushes, the seconds (wall and CPU) to the second and the mean
    pushes of a success with two decimals."""
    found = set()
    for path in sorted(folder.glob("*.json")):
        results = load_results(path)
        found |= {f"{100 * results['success_rate']:.1f}", str(results["episodes"]), str(results["pushes"]),
                  f"{results['seconds']:.0f}", f"{results['cpu_seconds']:.0f}", f"{results['mean_pushes']:.2f}"}
        test = results.get("against_2d")
        if test:
            found |= {f"{100 * test['success_rate_2d']:.1f}", f"{100 * abs(test['difference']):.1f}",
                      str(test["only_a"]), str(test["only_b"]), f"{test['p']:.3f}"}
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policies", nargs="+", default=list(HEURISTIC_POLICIES), choices=HEURISTIC_POLICIES)
    parser.add_argument("--episodes", type=int, default=REPRODUCTION.episodes)
    parser.add_argument("--out", type=Path, default=Path("results/twin/evaluations"))
    parser.add_argument("--against", type=Path, default=Path("results/paper/evaluations"),
                        help="the folder of the 2D evaluations to compare with (default: the paper run's)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    try:
        check_writable(args.out, "twin evaluations", folder=True)
    except OSError as error:
        parser.error(str(error))
    config, twin = SingulationConfig(), TwinConfig()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.policies:
        path = args.out / f"{name}.json"
        if path.exists():
            kept = load_results(path)
            if all(kept.get(k) == v for k, v in identity(name, args.episodes, config, twin).items()):
                print(f"{name}: kept {path}")
                continue
        print(f"{name}: {args.episodes} episodes in the twin", flush=True)
        results = evaluate_in_twin(name, args.episodes, config, twin)
        results["against_2d"] = against_2d(results, args.against)
        save_results(results, path)
        line = (f"{name}: success {100 * results['success_rate']:.1f} % in 3D; {results['pushes']} pushes in "
                f"{results['seconds']:.0f} s ({results['cpu_seconds']:.0f} s CPU, "
                f"{1000 * results['seconds_per_push']:.0f} ms a push)")
        if results["against_2d"]:
            test = results["against_2d"]
            line += (f"; 2D {100 * test['success_rate_2d']:.1f} %, 3D - 2D {100 * test['difference']:+.1f} points "
                     f"(3D only {test['only_a']}, 2D only {test['only_b']}, McNemar p {test['p']:.3f})")
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
