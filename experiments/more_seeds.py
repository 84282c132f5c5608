"""More training seeds for a finished run: seeds 3 and 4 of the agents whose answer hinges on the seed.

    OMP_NUM_THREADS=1 python experiments/more_seeds.py --run runs/paper --seeds 3 4

One long, resumable job (run it again after a stop: every step keeps what it finished). Steps, in order:

1. the run's dataset and autoencoder, made again if the folder lacks them (``singlib collect`` and ``singlib
   train-ae`` with the run's defaults), then checked against the data fingerprint of the committed agents of
   ``--records`` (results/paper), so that the new seeds learn from the same arrays, bit for bit;
2. the agents, in the order of ``AGENTS`` (the ones the evidence needs most first): RL, then RL+BC-ES at the lambda
   the run's sweep chose, then RL-ES and RL-LES, then BC-ES; the paper's agents into ``<run>/agents``, those beyond
   the paper into ``<run>/beyond/agents``, each as ``singlib reproduce`` and ``--beyond`` name them;
3. each new agent's evaluation right after its training (best and last checkpoint, the run's 200 evaluation scenes),
   into ``<run>/evaluations`` and ``<run>/beyond/evaluations`` under the name of its place in the seed list
   0, 1, 2, 3, 4 (``singlib.reproduce.evaluation_file``): the committed seeds 0-2 keep their files;
4. after each step, its agents published into the records (``publish``: config, log, report, both float32 actors
   and the evaluations, with their digests) and every aggregate and test of results/paper and results/beyond
   written again from the evaluations there, and both folders sealed (``write_records``). ``--publish-only`` does
   this alone for the steps whose agents are trained and evaluated.

The seeds' place in a batched ensemble changes their bits (``singlib.training.plan_work``), so the plan is fixed
here: each step's agents train as ``train_many`` plans them on ``--workers`` cores. See docs/evidence.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from singlib.actor_input import ActorInput, training_arrays
from singlib.autoencoder import load_autoencoder
from singlib.config import REPRODUCTION, AutoencoderConfig, DatasetConfig, DDPGConfig
from singlib.dataset import collect, load_dataset
from singlib.ddpg_training import data_fingerprint
from singlib.evaluation import evaluate, load_results, save_results
from singlib.beyond import write_beyond_records
from singlib.files import atomic_copy, atomic_write_text, json_text, read_json, seal
from singlib.reproduce import RUN_FIGURES, evaluation_file, redraw_run_figures, write_run_records
from singlib.training import Member, train_autoencoder_on_dataset, train_many

COMMITTED_SEEDS = REPRODUCTION.seeds
"""The seeds the committed records already hold (0, 1, 2): the new ones come after them in the seed list."""

AGENTS = (("paper", ("rl",)), ("beyond", ("rl-bc-es",)), ("paper", ("rl-es", "rl-les")), ("beyond", ("bc-es",)))
"""The training steps in order: (where the agents go, their policies). RL and RL+BC-ES first: the README's
method comparisons hinge on them."""


def chosen_lambda(records: Path, policy: str) -> float | None:
    """The lambda the committed sweep chose for a DDPG+BC policy (None for any other policy)."""
    if not policy.startswith("rl-bc-"):
        return None
    return float(read_json(records / "beyond" / "sweep.json", "the lambda sweep")["chosen"][policy])


def check_same_data(run: Path, records: Path) -> None:
    """Refuse to go on unless the run's training arrays (the dataset through the run's autoencoder, sparse reward) are
    bit for bit those the committed agents were trained on: their ``data_fingerprint`` (``singlib.ddpg``). The
    autoencoder file's own digest cannot show it: the file also records its training time and thread count."""
    committed = read_json(records / "paper" / "agents" / "rl_seed0" / "config.json", "a committed agent's config")
    data = training_arrays(load_dataset(run / "dataset"), ActorInput(run / "autoencoder.pt"), "sparse",
                           cache_dir=run / "dataset")
    fingerprint = data_fingerprint(data)
    if fingerprint != committed["data_fingerprint"]:
        sys.exit(f"more_seeds: the training arrays of {run} have fingerprint {fingerprint}, the committed agents' "
                 f"{committed['data_fingerprint']}: the new seeds would learn from other data")
    print(f"[more_seeds] the training arrays are the committed agents' ({fingerprint})", flush=True)


def make_data(run: Path, workers: int) -> None:
    dataset = DatasetConfig()
    collect(dataset.transitions, run / "dataset", seed=dataset.seed, workers=workers,
            episodes_per_chunk=dataset.episodes_per_chunk)
    if not (run / "autoencoder.pt").exists():
        train_autoencoder_on_dataset(run / "dataset", run / "autoencoder.pt", ae_config=AutoencoderConfig(),
                                     threads="all")
    print(f"[more_seeds] autoencoder: {load_autoencoder(run / 'autoencoder.pt').extra.get('seconds', 0):.0f} s "
          "of training", flush=True)


def evaluate_agent(folder: Path, evaluations: Path, policy: str, seed_index: int, workers: int) -> None:
    """Best and last checkpoint of one agent on the run's evaluation scenes, each kept once written."""
    evaluations.mkdir(parents=True, exist_ok=True)
    for checkpoint, actor in (("best", "actor.pt"), ("last", "actor_last.pt")):
        path = evaluation_file(evaluations, policy, seed_index, checkpoint)
        if path.exists() and load_results(path).get("model") == str(folder / actor):
            continue
        results = evaluate(policy, episodes=REPRODUCTION.episodes, seed=REPRODUCTION.evaluation_seed,
                           workers=workers, model=str(folder / actor), progress=False)
        save_results(results, path)
        print(f"[more_seeds] {path.name}: success {100 * results['success_rate']:.1f} %", flush=True)


AGENT_RECORDS = ("config.json", "log.csv", "actor.pt", "actor_last.pt")
"""What an agent's record folder keeps beside its report.json: its config, training log and its two actors (the
chosen epoch and the last, float32), each with its digest."""


def relative_to_here(path: str) -> str:
    """A path the run recorded, relative to the working folder when it lies inside it (the committed records name
    ``runs/paper/...``, not a machine's absolute path)."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path


def publish(base: Path, records: Path, members: list, seed_list: list[int]) -> None:
    """Copy finished agents and their evaluations from a run (``base``: ``<run>`` or ``<run>/beyond``) into the
    committed records (``records``: results/paper or results/beyond), then write the records' aggregates and tests
    again from every evaluation there (seeds 0-2 untouched)."""
    for m in members:
        source, target = base / "agents" / m.folder_name(), records / "agents" / m.folder_name()
        report = read_json(source / "report.json", "agent report")
        report.update({k: relative_to_here(report[k]) for k in ("dataset", "autoencoder_path")})
        published = target / "report.json"
        if published.is_file():
            # Finishing a resumed call again rewrites the run's report with that call's own (short) time: a
            # published report that differs only there keeps the time of the call that trained the agent.
            before = read_json(published, "published agent report")
            if {k: v for k, v in before.items() if k != "call_seconds"} == \
                    {k: v for k, v in report.items() if k != "call_seconds"}:
                report["call_seconds"] = before.get("call_seconds", report["call_seconds"])
        target.mkdir(parents=True, exist_ok=True)
        for name in AGENT_RECORDS:
            atomic_copy(source / name, target / name)
        atomic_write_text(target / "report.json", json_text(report, indent=1), digest=True)
        for checkpoint in ("best", "last"):
            path = evaluation_file(base / "evaluations", m.policy, seed_list.index(m.seed), checkpoint)
            (records / "evaluations").mkdir(parents=True, exist_ok=True)
            atomic_copy(path, records / "evaluations" / path.name)
    print(f"[more_seeds] published {[m.folder_name() for m in members]} into {records}", flush=True)


def write_records(records: Path, figures_out: Path) -> None:
    """results/paper's and results/beyond's aggregates, tests and results.md, from their evaluations; then both
    folders sealed again (``singlib.files.seal``: the sidecars of what was just written folded into each folder's
    SHA256SUMS); then the paper run's figures that its seeds decide drawn again into ``figures_out``
    (``singlib.reproduce.redraw_run_figures``)."""
    write_run_records(records / "paper", "singlib reproduce --out runs/paper; python experiments/more_seeds.py "
                                         "--run runs/paper")
    write_beyond_records(records / "beyond", records / "paper", "singlib reproduce --out runs/paper --beyond; "
                         "python experiments/more_seeds.py --run runs/paper")
    seal(records / "paper")
    seal(records / "beyond")
    redraw_run_figures(records / "paper", figures_out)
    print(f"[more_seeds] rewrote the records of {records / 'paper'} and {records / 'beyond'}, and {figures_out}'s "
          f"{', '.join(RUN_FIGURES)}", flush=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="the run's folder (its dataset and autoencoder)")
    parser.add_argument("--records", type=Path, default=Path("results"), help="the committed records")
    parser.add_argument("--figures", type=Path, default=Path("figures"),
                        help="where the run's figures are drawn again (the README's and docs' figures)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4])
    parser.add_argument("--workers", type=int, default=REPRODUCTION.workers)
    parser.add_argument("--steps", type=int, default=len(AGENTS), help="stop after this many training steps")
    parser.add_argument("--publish-only", action="store_true",
                        help="publish the steps whose agents are trained and evaluated, then stop")
    args = parser.parse_args(argv)
    seed_list = [*COMMITTED_SEEDS, *args.seeds]
    if args.publish_only:
        done = []
        for where, policies in AGENTS[:args.steps]:
            base = args.run if where == "paper" else args.run / "beyond"
            members = [Member.of((p, s, chosen_lambda(args.records, p))) for p in policies for s in args.seeds]
            if all(evaluation_file(base / "evaluations", m.policy, seed_list.index(m.seed), c).is_file()
                   for m in members for c in ("best", "last")):
                publish(base, args.records / where, members, seed_list)
                done.append(where)
        if done:
            write_records(args.records, args.figures)
        return
    start = time.perf_counter()
    make_data(args.run, args.workers)
    check_same_data(args.run, args.records)
    for where, policies in AGENTS[:args.steps]:
        base = args.run if where == "paper" else args.run / "beyond"
        members = [Member.of((p, s, chosen_lambda(args.records, p))) for p in policies for s in args.seeds]
        print(f"[more_seeds] training {[m.folder_name() for m in members]} ...", flush=True)
        train_many(args.run / "dataset", args.run / "autoencoder.pt", base / "agents", members=members,
                   workers=args.workers, ddpg=DDPGConfig(**REPRODUCTION.ddpg_overrides()),
                   validation_scenes=REPRODUCTION.validation_scenes)
        for m in members:
            evaluate_agent(base / "agents" / m.folder_name(), base / "evaluations", m.policy,
                           seed_list.index(m.seed), args.workers)
        publish(base, args.records / where, members, seed_list)
        write_records(args.records, args.figures)
        print(f"[more_seeds] {json.dumps([m.folder_name() for m in members])} done after "
              f"{(time.perf_counter() - start) / 60:.0f} min", flush=True)


if __name__ == "__main__":
    main()
