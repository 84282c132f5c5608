"""The ``singlib`` command: ``singlib demo``, ``singlib bench``, ``singlib config``."""

from __future__ import annotations

import argparse
import json
import sys


def _demo(args):
    from .demo import run_demo
    run_demo(episodes=args.episodes, seed=args.seed, policy=args.policy, out=args.out)


def _bench(args):
    from .bench import format_benchmark, run_benchmark
    figures = run_benchmark(resets=args.resets, pushes=args.pushes, seed=args.seed, progress=not args.quiet)
    print(format_benchmark(figures))
    if args.json:
        print(json.dumps(figures, indent=2))


def _evaluate(args):
    from .evaluation import evaluate, format_summary, save_results
    from .policies import ModelNotFoundError
    try:
        results = evaluate(args.policy, episodes=args.episodes, seed=args.seed, scene_set=args.scenes,
                           workers=args.workers, model=args.model, progress=not args.quiet)
    except ModelNotFoundError as error:
        print(f"singlib evaluate: {error}", file=sys.stderr)
        return 2
    print(format_summary(results))
    if args.out:
        print(f"wrote {save_results(results, args.out)}")
    return 0


def _collect(args):
    from .dataset import collect
    m = collect(args.transitions, args.out, seed=args.seed, workers=args.workers,
                episodes_per_chunk=args.episodes_per_chunk, progress=not args.quiet)
    counts = ", ".join(f"{k} {v}" for k, v in m["terminal_counts"].items())
    print(f"dataset {args.out}: {m['transitions']} transitions in {m['episodes']} episodes ({m['states']} states)\n"
          f"  endings: {counts}\n"
          f"  on disk: {m['bytes_on_disk'] / 1e6:.1f} MB; this run took {m['seconds']:.1f} s with {args.workers} "
          "worker(s)")
    return 0


def _config(args):
    from .config import SingulationConfig
    print(SingulationConfig.describe())


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="singlib", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="run a few episodes and save a picture of every push")
    demo.add_argument("--episodes", type=int, default=3)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--policy", default="random", choices=["random", "es", "les"])
    demo.add_argument("--out", default="out", help="folder for demo_<policy>.png")
    demo.set_defaults(func=_demo)

    bench = sub.add_parser("bench", help="time resets, pushes, raw physics and the empty space map")
    bench.add_argument("--resets", type=int, default=200)
    bench.add_argument("--pushes", type=int, default=500)
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--json", action="store_true", help="also print the figures as JSON")
    bench.add_argument("--quiet", action="store_true", help="no progress bars")
    bench.set_defaults(func=_bench)

    ev = sub.add_parser("evaluate", help="run a policy on the fixed evaluation scenes and write JSON")
    ev.add_argument("--policy", required=True, choices=["random", "es", "les", "rl", "rl-es", "rl-les"])
    ev.add_argument("--episodes", type=int, default=200)
    ev.add_argument("--seed", type=int, default=1, help="the scene set's seed (the code's default: 1)")
    ev.add_argument("--scenes", default="evaluation", choices=["evaluation", "validation"])
    ev.add_argument("--workers", type=int, default=2, help="processes; results do not depend on it")
    ev.add_argument("--model", default=None, help="a trained actor for rl* policies")
    ev.add_argument("--out", default=None, help="JSON file for the results and every episode's record")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.set_defaults(func=_evaluate)

    co = sub.add_parser("collect", help="collect the offline dataset of random pushes (resumable)")
    co.add_argument("--transitions", type=int, required=True)
    co.add_argument("--out", required=True, help="dataset folder (manifest.json + chunk_*.npz)")
    co.add_argument("--seed", type=int, default=0)
    co.add_argument("--workers", type=int, default=2, help="processes; the data do not depend on it")
    co.add_argument("--episodes-per-chunk", type=int, default=100)
    co.add_argument("--quiet", action="store_true", help="no progress bar")
    co.set_defaults(func=_collect)

    config = sub.add_parser("config", help="print every constant with its default, unit and source")
    config.set_defaults(func=_config)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("episodes", "resets", "pushes", "workers", "transitions", "episodes_per_chunk"):
        if getattr(args, name, 1) is not None and getattr(args, name, 1) < 1:
            print(f"singlib {args.command}: --{name} must be at least 1", file=sys.stderr)
            return 2
    return args.func(args) or 0


if __name__ == "__main__":
    sys.exit(main())
