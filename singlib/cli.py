"""The ``singlib`` command: ``singlib demo``, ``singlib bench``, ``singlib config``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .agents import LEARNED_POLICIES, POLICY_OF_SCHEME, ModelNotFoundError, run_name, ship_models
from .autoencoder import AutoencoderConfig
from .bench import format_benchmark, run_benchmark
from .config import SingulationConfig
from .dataset import collect
from .demo import run_demo
from .evaluation import evaluate, format_summary, save_results
from .reproduce import ReproduceSettings, reproduce
from .training import train_agent, train_autoencoder_on_dataset, train_many


def _demo(args):
    run_demo(episodes=args.episodes, seed=args.seed, policy=args.policy, out=args.out)


def _bench(args):
    figures = run_benchmark(resets=args.resets, pushes=args.pushes, seed=args.seed, progress=not args.quiet)
    print(format_benchmark(figures))
    if args.json:
        print(json.dumps(figures, indent=2))


def _evaluate(args):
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
    m = collect(args.transitions, args.out, seed=args.seed, workers=args.workers,
                episodes_per_chunk=args.episodes_per_chunk, progress=not args.quiet)
    counts = ", ".join(f"{k} {v}" for k, v in m["terminal_counts"].items())
    print(f"dataset {args.out}: {m['transitions']} transitions in {m['episodes']} episodes ({m['states']} states)\n"
          f"  endings: {counts}\n"
          f"  on disk: {m['bytes_on_disk'] / 1e6:.1f} MB; this run took {m['seconds']:.1f} s with {args.workers} "
          "worker(s)")
    return 0


def _train_ae(args):
    config = AutoencoderConfig(epochs=args.epochs, seed=args.seed, latent_dim=args.latent_dim)
    report = train_autoencoder_on_dataset(args.dataset, args.out, max_images=args.images, ae_config=config,
                                          progress=not args.quiet)
    iou = ", ".join(f"{k} {v:.3f}" for k, v in report["iou_val"].items())
    print(f"autoencoder {args.out}: {report['images_train']} training / {report['images_val']} held-out images, "
          f"{report['seconds'] / 60:.1f} min\n  held-out IoU: {iou}\n"
          f"  dead latent units: {report['dead_units']} of {report['latent_dim']}")
    return 0


def _train(args):
    overrides = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size),
                                   ("polyak_convention", args.polyak), ("critic_input", args.critic_input))
                 if v is not None}
    if args.no_shuffle:
        overrides["shuffle"] = False
    out = args.out or f"runs/{run_name(POLICY_OF_SCHEME[args.reward], args.seed)}"
    report = train_agent(args.dataset, args.autoencoder, args.reward, out, seed=args.seed, ddpg_overrides=overrides,
                         validation_scenes=args.validation_scenes, progress=not args.quiet)
    print(f"agent {out}/actor.pt ({report['policy']}, seed {args.seed}): best validation success "
          f"{report['best_validation']:.3f} at epoch {report['best_epoch']}, {report['seconds'] / 60:.1f} min")
    return 0


def _train_all(args):
    overrides = {k: v for k, v in (("epochs", args.epochs), ("batch_size", args.batch_size)) if v is not None}
    reports = train_many(args.dataset, args.autoencoder, args.out, rewards=args.rewards, seeds=args.seeds,
                         workers=args.workers, ddpg_overrides=overrides, validation_scenes=args.validation_scenes,
                         progress=not args.quiet)
    for r in reports:
        print(f"{r['policy']:7s} seed {r['seed']}: best validation {r['best_validation']:.3f} at epoch "
              f"{r['best_epoch']}, {r['seconds'] / 60:.1f} min")
    return 0


def _reproduce(args):
    if args.quick:
        settings = ReproduceSettings(out=Path(args.out), quick=True, episodes=args.episodes or 50,
                                     workers=args.workers)
    else:
        settings = ReproduceSettings(out=Path(args.out), episodes=args.episodes or 200, workers=args.workers,
                                     seeds=tuple(args.seeds), epochs=args.epochs, batch_size=args.batch_size)
    command = "singlib reproduce " + " ".join(sys.argv[2:])
    path = reproduce(settings, command=command)
    print(path.read_text())
    print(f"wrote {path} and the figures in {Path(args.out) / 'figures'}")
    if args.ship and not args.quick:
        args.run, args.seed = args.out, 0
        _ship(args)
    return 0


def _ship(args):
    run = Path(args.run)
    agents = {p: run / "agents" / run_name(p, args.seed) for p in LEARNED_POLICIES}
    sizes = ship_models(run / "autoencoder.pt", {p: a / "actor.pt" for p, a in agents.items()},
                        logs={p: a / "log.csv" for p, a in agents.items()})
    print("shipped into singlib/models/: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in sizes.items()))
    return 0


def _config(args):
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

    ae = sub.add_parser("train-ae", help="train the cross-entropy autoencoder on a dataset's visual states")
    ae.add_argument("--dataset", required=True)
    ae.add_argument("--out", required=True, help="model file, e.g. runs/autoencoder.pt")
    ae.add_argument("--images", type=int, default=30000, help="at most this many states, by whole episodes")
    ae.add_argument("--epochs", type=int, default=10)
    ae.add_argument("--latent-dim", type=int, default=256)
    ae.add_argument("--seed", type=int, default=0)
    ae.add_argument("--quiet", action="store_true")
    ae.set_defaults(func=_train_ae)

    tr = sub.add_parser("train", help="train one asymmetric DDPG agent offline (resumes from its last checkpoint)")
    tr.add_argument("--reward", required=True, choices=["sparse", "es", "les"])
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--dataset", required=True)
    tr.add_argument("--autoencoder", required=True)
    tr.add_argument("--out", default=None, help="checkpoint folder (default runs/<reward>_seed<seed>)")
    tr.add_argument("--epochs", type=int, default=None, help="default 50 (paper)")
    tr.add_argument("--batch-size", type=int, default=None, help="default 32 (paper)")
    tr.add_argument("--polyak", choices=["conventional", "authors"], default=None)
    tr.add_argument("--critic-input", choices=["full_state", "actor"], default=None,
                    help="what the critic sees (default full_state, the paper's asymmetric critic; actor: an ablation)")
    tr.add_argument("--no-shuffle", action="store_true",
                    help="the stored order every epoch, as the released code (an ablation)")
    tr.add_argument("--validation-scenes", type=int, default=50)
    tr.add_argument("--quiet", action="store_true")
    tr.set_defaults(func=_train)

    ta = sub.add_parser("train-all", help="train every (reward, seed) agent on worker processes (resumable)")
    ta.add_argument("--dataset", required=True)
    ta.add_argument("--autoencoder", required=True)
    ta.add_argument("--out", required=True, help="folder; each agent in <policy>_seed<seed>/")
    ta.add_argument("--rewards", nargs="+", default=["sparse", "es", "les"], choices=["sparse", "es", "les"])
    ta.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ta.add_argument("--workers", type=int, default=2)
    ta.add_argument("--epochs", type=int, default=None)
    ta.add_argument("--batch-size", type=int, default=None)
    ta.add_argument("--validation-scenes", type=int, default=50)
    ta.add_argument("--quiet", action="store_true")
    ta.set_defaults(func=_train_all)

    rp = sub.add_parser("reproduce", help="the paper end to end: every figure and results.md (resumable)")
    rp.add_argument("--out", required=True)
    rp.add_argument("--quick", action="store_true", help="shipped models and 50 scenes: a few minutes")
    rp.add_argument("--episodes", type=int, default=None, help="evaluation scenes (default 200, quick 50)")
    rp.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds of the full run")
    rp.add_argument("--workers", type=int, default=2)
    rp.add_argument("--epochs", type=int, default=20, help="DDPG epochs (paper 50; 20 fits this CPU's budget)")
    rp.add_argument("--batch-size", type=int, default=128, help="DDPG batch (paper 32)")
    rp.add_argument("--ship", action="store_true", help="then ship the seed-0 agents and the autoencoder")
    rp.set_defaults(func=_reproduce)

    sh = sub.add_parser("ship", help="copy a full run's autoencoder and seed-k actors into the package (float16)")
    sh.add_argument("--run", required=True, help="the folder of `singlib reproduce --out`")
    sh.add_argument("--seed", type=int, default=0)
    sh.set_defaults(func=_ship)

    config = sub.add_parser("config", help="print every constant with its default, unit and source")
    config.set_defaults(func=_config)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("episodes", "resets", "pushes", "workers", "transitions", "episodes_per_chunk"):
        if getattr(args, name, 1) is not None and getattr(args, name, 1) < 1:
            print(f"singlib {args.command}: --{name} must be at least 1", file=sys.stderr)
            return 2
    try:
        return args.func(args) or 0
    except (FileNotFoundError, ValueError) as error:   # bad input: one clear line, no traceback
        print(f"singlib {args.command}: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
