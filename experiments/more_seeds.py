"""More training seeds for a finished run: seeds 3 and 4 of the agents whose answer hinges on the seed.

    OMP_NUM_THREADS=1 python experiments/more_seeds.py --run runs/paper --seeds 3 4

One long, resumable job (run it again after a stop: every step keeps what it finished). Steps, in order:

1. the run's dataset and autoencoder, made again if the folder lacks them (``singlib collect`` and ``singlib
   train-ae`` with the run's defaults), then checked against the fingerprint and digest that the committed
   agents of ``--records`` (results/paper) were trained with, so that the new seeds learn from the same data;
2. the agents, in the order of ``AGENTS`` (the ones the evidence needs most first): RL, then RL+BC-ES at the lambda
   the run's sweep chose, then RL-ES and RL-LES, then BC-ES; the paper's agents into ``<run>/agents``, those beyond
   the paper into ``<run>/beyond/agents``, each as ``singlib reproduce`` and ``--beyond`` name them;
3. each new agent's evaluation right after its training (best and last checkpoint, the run's 200 evaluation scenes),
   into ``<run>/evaluations`` and ``<run>/beyond/evaluations`` under the name of its place in the seed list
   0, 1, 2, 3, 4 (``singlib.reproduce.evaluation_file``): the committed seeds 0-2 keep their files.

The seeds' place in a batched ensemble changes their bits (``singlib.training.plan_work``), so the plan is fixed
here: each step's agents train as ``train_many`` plans them on ``--workers`` cores. See docs/evidence.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from singlib.autoencoder import load_autoencoder
from singlib.config import AutoencoderConfig, DatasetConfig, ReproductionConfig
from singlib.dataset import collect
from singlib.evaluation import evaluate, load_results, save_results
from singlib.files import file_digest, read_json
from singlib.reproduce import evaluation_file
from singlib.training import Member, train_autoencoder_on_dataset, train_many

REPRODUCTION = ReproductionConfig()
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
    """Refuse to go on when the run's autoencoder is not the one the committed agents were trained with."""
    report = read_json(records / "paper" / "agents" / "rl_seed0" / "report.json", "a committed agent's report")
    digest = file_digest(run / "autoencoder.pt")
    if digest != report["autoencoder_digest"]:
        sys.exit(f"more_seeds: {run / 'autoencoder.pt'} has digest {digest}, the committed agents' autoencoder "
                 f"{report['autoencoder_digest']}: the new seeds would learn from another autoencoder")
    print(f"[more_seeds] the autoencoder is the committed agents' ({digest})", flush=True)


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


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="the run's folder (its dataset and autoencoder)")
    parser.add_argument("--records", type=Path, default=Path("results"), help="the committed records")
    parser.add_argument("--seeds", type=int, nargs="+", default=[3, 4])
    parser.add_argument("--workers", type=int, default=REPRODUCTION.workers)
    parser.add_argument("--steps", type=int, default=len(AGENTS), help="stop after this many training steps")
    args = parser.parse_args(argv)
    seed_list = [*COMMITTED_SEEDS, *args.seeds]
    start = time.perf_counter()
    make_data(args.run, args.workers)
    check_same_data(args.run, args.records)
    for where, policies in AGENTS[:args.steps]:
        base = args.run if where == "paper" else args.run / "beyond"
        members = [Member.of((p, s, chosen_lambda(args.records, p))) for p in policies for s in args.seeds]
        print(f"[more_seeds] training {[m.folder_name() for m in members]} ...", flush=True)
        train_many(args.run / "dataset", args.run / "autoencoder.pt", base / "agents", members=members,
                   workers=args.workers, ddpg_overrides=REPRODUCTION.ddpg_overrides(),
                   validation_scenes=REPRODUCTION.validation_scenes)
        for m in members:
            evaluate_agent(base / "agents" / m.folder_name(), base / "evaluations", m.policy,
                           seed_list.index(m.seed), args.workers)
        print(f"[more_seeds] {json.dumps([m.folder_name() for m in members])} done after "
              f"{(time.perf_counter() - start) / 60:.0f} min", flush=True)


if __name__ == "__main__":
    main()
