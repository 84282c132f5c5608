"""Two revisions of the trainer side by side: seconds per agent-epoch of ``singlib train-all``, same data, same time.

    python benchmarks/bench_revisions.py --old REV --new REV --dataset RUN/dataset --autoencoder RUN/autoencoder.pt \
        [--rewards sparse es] [--seeds 0 1] [--epochs 1] [--rounds 2]

A run's stage times cannot say whether a change to the trainer made it faster: this machine's speed moves by up to
2x between days. This benchmark runs the two revisions at the same time instead, one process each on its own core
(``--workers 1 --threads 1``, OMP_NUM_THREADS=1), so that whatever else the machine does hits both alike; every round
swaps which one starts first. Each revision is exported with ``git archive`` into a temporary folder and imported
from there (PYTHONPATH), with this interpreter and its installed packages.

Both train the same agents (``--rewards`` x ``--seeds``, one batched ensemble of K members) for ``--epochs`` epochs
on a copy of the dataset each (so that neither writes its caches beside the original; world-config fields newer than
the old revision are dropped from the copy's manifest where they hold their defaults), with the default
validation scenes. Printed per round and revision: the seconds per agent-epoch from the agents' ``log.csv`` (an epoch's
batched steps shared among its members, plus each member's validation), the process's CPU seconds (this also
counts the first call's actor-input cache), and the ratio new / old of the median over rounds. With 9 agents
trained as 2 such ensembles, the agents stage lasts about 450 / 2 agent-epochs times the printed figure.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parent.parent


def export_revision(revision: str, into: Path) -> str:
    """Write ``revision``'s tree into ``into``; return its short hash."""
    commit = subprocess.run(["git", "-C", str(REPOSITORY), "rev-parse", "--short", revision], check=True,
                            capture_output=True, text=True).stdout.strip()
    into.mkdir(parents=True)
    archive = subprocess.Popen(["git", "-C", str(REPOSITORY), "archive", commit], stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(into)], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit(f"bench_revisions: git archive {revision} failed")
    return commit


def world_fields(source: Path) -> set[str]:
    """The SingulationConfig fields the revision in ``source`` knows."""
    code = "import dataclasses; from singlib.config import SingulationConfig as C; " \
           "print(' '.join(f.name for f in dataclasses.fields(C)))"
    names = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(source)), check=True,
                           capture_output=True, text=True, cwd=source).stdout.split()
    return set(names)


def readable_by(dataset: Path, known: set[str]) -> list[str]:
    """Drop from ``dataset``'s manifest the world-config fields an older revision does not know, where they hold
    their defaults (so the world is the same), and rewrite its digest; refuse a field that does not."""
    from singlib.config import SingulationConfig
    from singlib.files import atomic_write_json, read_json

    manifest_path = dataset / "manifest.json"
    manifest = read_json(manifest_path, "dataset manifest")
    defaults = SingulationConfig().to_dict()
    dropped = sorted(set(manifest["config"]) - known)
    for name in dropped:
        if manifest["config"][name] != defaults.get(name):
            raise SystemExit(f"bench_revisions: the dataset's world sets {name}, which the old revision cannot read")
        del manifest["config"][name]
    if dropped:
        atomic_write_json(manifest_path, manifest, digest=True)
    return dropped


def start_training(source: Path, dataset: Path, out: Path, args) -> subprocess.Popen:
    """``singlib train-all`` of the revision in ``source``, one process and one thread, its output to out.log."""
    env = dict(os.environ, PYTHONPATH=str(source), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    command = [sys.executable, "-c", "import sys; from singlib.cli import main; sys.exit(main())", "train-all",
               "--out", str(out), "--dataset", str(dataset), "--autoencoder", str(args.autoencoder),
               "--rewards", *args.rewards, "--seeds", *map(str, args.seeds), "--epochs", str(args.epochs),
               "--workers", "1", "--threads", "1", "--quiet"]
    with open(out.with_suffix(".log"), "w", encoding="utf-8") as log:     # the child keeps its own copy
        return subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=source)


def wait_with_cpu(process: subprocess.Popen) -> float:
    """Wait for ``process``; return its CPU seconds (user + system)."""
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_utime + usage.ru_stime


def seconds_per_agent_epoch(out: Path) -> float:
    """Mean of the ``seconds`` column over every agent's log.csv under ``out``."""
    seconds = []
    for log in sorted(out.glob("*/log.csv")):
        with open(log, encoding="utf-8", newline="") as file:
            seconds += [float(row["seconds"]) for row in csv.DictReader(file)]
    if not seconds:
        raise SystemExit(f"bench_revisions: no epochs were logged under {out} (see {out.with_suffix('.log')})")
    return statistics.fmean(seconds)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", required=True, help="the revision to compare against (a commit, tag or branch)")
    parser.add_argument("--new", default="HEAD", help="the revision measured (default: %(default)s)")
    parser.add_argument("--dataset", type=Path, required=True, help="a dataset folder (copied, never written)")
    parser.add_argument("--autoencoder", type=Path, required=True, help="the autoencoder both revisions use")
    parser.add_argument("--rewards", nargs="+", default=["sparse", "es"], help="default: %(default)s")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1], help="default: %(default)s")
    parser.add_argument("--epochs", type=int, default=1, help="default: %(default)s")
    parser.add_argument("--rounds", type=int, default=2, help="default: %(default)s")
    args = parser.parse_args(argv)
    if not hasattr(os, "wait4"):
        raise SystemExit("bench_revisions: needs a POSIX system (os.wait4 gives each revision's CPU time)")
    if not (args.dataset / "manifest.json").is_file():
        raise SystemExit(f"bench_revisions: {args.dataset} is not a dataset folder (no manifest.json)")
    if not args.autoencoder.is_file():
        raise SystemExit(f"bench_revisions: no autoencoder at {args.autoencoder}")
    if (os.cpu_count() or 1) < 2:
        print("bench_revisions: fewer than 2 cores, the two revisions share one and the ratio still holds, but not "
              "the absolute times")

    with tempfile.TemporaryDirectory(prefix="bench_revisions_") as temporary:
        work = Path(temporary)
        revisions = {}
        for label in ("old", "new"):
            revisions[label] = export_revision(getattr(args, label), work / f"source_{label}")
        for label in revisions:
            shutil.copytree(args.dataset, work / f"dataset_{label}")
        dropped = readable_by(work / "dataset_old", world_fields(work / "source_old"))
        if dropped:
            print(f"the dataset copy's manifest drops {', '.join(dropped)} (at their defaults) for the old revision")
        agents = len(args.rewards) * len(args.seeds)
        print(f"old = {revisions['old']}, new = {revisions['new']}: {agents} agents in one ensemble, "
              f"{args.epochs} epoch(s), {args.rounds} round(s), both revisions at once")
        results = {label: {"seconds": [], "cpu": []} for label in revisions}
        for round_index in range(args.rounds):
            order = ("old", "new") if round_index % 2 == 0 else ("new", "old")
            processes, outs = {}, {}
            started = time.perf_counter()
            for label in order:
                outs[label] = work / f"round{round_index}_{label}"
                source, dataset = work / f"source_{label}", work / f"dataset_{label}"
                processes[label] = start_training(source, dataset, outs[label], args)
            cpu = {label: wait_with_cpu(processes[label]) for label in order}
            for label in order:
                if processes[label].returncode != 0:
                    log = outs[label].with_suffix(".log").read_text(encoding="utf-8")
                    raise SystemExit(f"bench_revisions: the {label} revision failed:\n{log[-2000:]}")
                results[label]["seconds"].append(seconds_per_agent_epoch(outs[label]))
                results[label]["cpu"].append(cpu[label])
            print(f"round {round_index + 1} ({time.perf_counter() - started:.0f} s wall): " + ", ".join(
                f"{label} {results[label]['seconds'][-1]:.1f} s/agent-epoch, {results[label]['cpu'][-1]:.0f} CPU s"
                for label in ("old", "new")))
            for label in order:
                shutil.rmtree(outs[label])
        median = {label: statistics.median(results[label]["seconds"]) for label in results}
        print(f"median over rounds: old {median['old']:.1f} s, new {median['new']:.1f} s an agent-epoch; "
              f"new / old = {median['new'] / median['old']:.2f}")
        print(f"projected agents stage (450 agent-epochs on 2 cores): old {450 / 2 * median['old'] / 60:.0f} min, "
              f"new {450 / 2 * median['new'] / 60:.0f} min")


if __name__ == "__main__":
    main()
