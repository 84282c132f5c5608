"""The singlib command.

  singlib demo        a few episodes of a policy, a picture of every push (--gif: each episode animated)
  singlib bench       speed figures of the world (resets, pushes, physics, the empty space map)
  singlib evaluate    a policy on the fixed evaluation scenes: success with a Wilson interval, every episode
  singlib grade-policy FILE  an instructor's grade of a learner's policy class: in its own process, on unseen scenes
  singlib collect     the offline dataset of random pushes (resumable)
  singlib train-ae    the cross-entropy autoencoder on a dataset's visual states
  singlib train       one DDPG agent offline (resumable)
  singlib train-all   every (reward, seed) agent on worker processes (resumable)
  singlib reproduce   the paper end to end: every figure and results.md (resumable)
  singlib ship        copy a run's autoencoder and seed-k actors into the package
  singlib config      every stage's constants with default, unit and source
  singlib course DIR  copy the course's notebooks into a folder of yours (keeps the ones you edited)
  singlib export-minari  the dataset (or ES/LES episodes) as a Minari dataset (pip install "singlib[minari]")

`singlib COMMAND --help` lists a command's options with their defaults. The options of a stage are derived from
its config dataclass in singlib.config (each default and valid range lives there, once).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import inspect
import json
import re
import shlex
import signal
import sys
from pathlib import Path

from .agents import (LEARNED_POLICIES, MODEL_DIR, POLICY_NAMES, ModelNotFoundError, policy_of, run_name,
                     ship_models)
from .bench import format_benchmark, run_benchmark
from .config import (BACKENDS, DEVICE_CHOICES, ENSEMBLE_THREADS, PRESETS, SCENES_LIMIT, SEED_RANGE, STAGE_CONFIGS,
                     WORKERS_RANGE, AutoencoderConfig,
                     DatasetConfig, DDPGConfig, Range, ReproductionConfig, check_memory, check_training_memory,
                     REPRODUCTION)
from .course import install_course
from .dataset import collect
from .demo import run_demo
from .evaluation import evaluate, format_summary, progress_file, save_results
from .files import check_writable, describe_os_error, output_lock
from .grading import (ACTION_TIME_LIMIT_S, LOAD_TIME_LIMIT_S, PolicyFileError, format_grade, grade_policy,
                      save_grade)
from .minari_export import RANDOM_PUSHES_ID, export_expert, export_minari
from .policies import HEURISTIC_POLICIES
from .processes import cap_workers
from .rewards import REWARD_SCHEMES
from .rollout import SCENE_SET_OFFSETS
from .shifts import describe_shifts, shifted_config

AE_THREADS_RANGE = Range(0, 1024, integer=True)
"""--threads of train-ae, --ae-threads of reproduce: 0 = every core."""
AE_THREADS_HELP = ("torch threads of the autoencoder's training, 0 = every core (default: %(default)s). The stage "
                   "runs alone, and on an idle 2-core machine 2 threads are faster than 1; on a machine whose cores "
                   "other jobs keep busy they are several times slower (use 1 there). The thread count changes the "
                   "trained weights slightly (float sums in another order)")


# --- options derived from the config dataclasses ---------------------------------------------------------------

def _first_sentence(text: str) -> str:
    match = re.match(r"(.+?[.;])(\s|$)", text)
    return (match.group(1) if match else text).rstrip(".;")


def _show(value) -> str:
    return " ".join(map(str, value)) if isinstance(value, tuple) else str(value)


def _register_range(parser, flag: str, dest: str, valid: Range | None):
    """Remember that option ``flag`` (stored as ``dest``) takes values in ``valid``: ``check_numbers`` checks
    them after parsing, before any work."""
    if valid is not None:
        ranges = dict(parser.get_default("ranges") or {})
        ranges[dest] = (flag, valid)
        parser.set_defaults(ranges=ranges)


def add_ranged(parser, flag: str, valid: Range, **options):
    """``parser.add_argument(flag, **options)`` for a number that must lie in ``valid``."""
    action = parser.add_argument(flag, **options)
    _register_range(parser, flag, action.dest, valid)
    return action


def add_config_options(parser, config_class, only=None, skip=(), prefix: str = "", defaults: dict | None = None):
    """One option per field of a config dataclass: ``--<prefix><field-name>``, typed from the default, its help
    from the field's doc, unit and source, showing the default; a field's valid range is checked after parsing
    (``check_numbers``). The option's own default is None ("the config's")."""
    group = parser.add_argument_group(f"{config_class.kind} (singlib.config.{config_class.__name__})")
    for f in dataclasses.fields(config_class):
        if (only is not None and f.name not in only) or f.name in skip:
            continue
        meta, default = f.metadata, (defaults or {}).get(f.name, f.default)
        unit = f", {meta['unit']}" if meta["unit"] not in ("-", "1") else ""
        text = f"{_first_sentence(meta['doc'])} [{meta['source']}{unit}] (default: {_show(default)})"
        options = {"dest": prefix.replace("-", "_") + f.name, "default": None, "help": text.replace("%", "%%")}
        if isinstance(f.default, bool):
            options["action"] = argparse.BooleanOptionalAction
        elif isinstance(f.default, tuple):
            options.update(nargs=meta["length"] or "+", type=type(f.default[0]), metavar=f.name.upper())
        else:
            options["type"] = type(f.default)
        if meta.get("choices"):
            options["choices"] = meta["choices"]
        flag = f"--{prefix}{f.name.replace('_', '-')}"
        group.add_argument(flag, **options)
        _register_range(parser, flag, options["dest"], meta.get("valid"))
    return group


DISTINCT_OPTIONS = ("rewards", "seeds")
"""List options whose values must differ: one agent folder per (reward, seed)."""


def check_numbers(args) -> None:
    """Every numeric option given is in its valid range, a count that costs memory fits in it
    (``singlib.config.check_memory``), no seed or reward is given twice; else ValueError naming the option."""
    for dest, (flag, valid) in (getattr(args, "ranges", None) or {}).items():
        value = getattr(args, dest, None)
        for v in value if isinstance(value, list) else [value]:
            if v is None:
                continue
            if problem := valid.problem(v):
                raise ValueError(f"{flag} {problem}")
            check_memory(flag, v, valid.bytes_each)
    for dest in DISTINCT_OPTIONS:
        value = getattr(args, dest, None)
        if isinstance(value, list) and len(set(value)) != len(value):
            raise ValueError(f"--{dest} names a value twice ({' '.join(map(str, value))}): the agents of a "
                             "(reward, seed) would train in one folder twice at once")


def config_changes(config_class, args, prefix: str = "") -> dict:
    """The fields of a config given on the command line (options left out keep the config's defaults)."""
    changes = {}
    for f in dataclasses.fields(config_class):
        value = getattr(args, prefix.replace("-", "_") + f.name, None)
        if value is not None:
            changes[f.name] = tuple(value) if isinstance(value, list) else value
    return changes


def config_from_args(config_class, args, prefix: str = ""):
    """A config from its defaults and the options given."""
    return dataclasses.replace(config_class(), **config_changes(config_class, args, prefix))


def _default(function, name: str):
    """A function parameter's default, so that the CLI shows the one the library uses."""
    return inspect.signature(function).parameters[name].default


# --- the commands ------------------------------------------------------------------------------------------------

def _demo(args):
    run_demo(episodes=args.episodes, seed=args.seed, policy=args.policy, out=args.out, gif=args.gif)


def _bench(args):
    figures = run_benchmark(resets=args.resets, pushes=args.pushes, seed=args.seed, progress=not args.quiet)
    print(format_benchmark(figures))
    if args.json:
        print(json.dumps(figures, indent=2))


def _evaluate(args):
    config = shifted_config(args.shift)          # the paper's world unless --shift; a bad shift: one line, exit 2
    try:
        results = evaluate(args.policy, episodes=args.episodes, seed=args.seed, scene_set=args.scenes,
                           workers=args.workers, model=args.model, autoencoder=args.autoencoder,
                           progress=not args.quiet, device=args.device, config=config,
                           keep_progress=progress_file(args.out) if args.out else None)
    except ModelNotFoundError as error:
        print(f"singlib evaluate: {error}", file=sys.stderr)
        return 2
    results["shifts"] = list(args.shift or [])
    print(format_summary(results) + (f"\n  shifted world  {', '.join(args.shift)}" if args.shift else ""))
    if args.out:
        print(f"wrote {save_results(results, args.out)}")
    return 0


def _grade_policy(args):
    try:
        grade = grade_policy(args.file, args.scenes, args.seed_offset, policy_class=args.policy_class,
                             action_time_limit=args.action_time_limit, load_time_limit=args.load_time_limit,
                             progress=not args.quiet)
    except PolicyFileError as error:                   # the learner's file: one line naming it and the problem
        print(f"singlib grade-policy: {error}", file=sys.stderr)
        return 1
    print(format_grade(grade))
    if args.out:
        print(f"wrote {save_grade(grade, args.out)}")
    return 0


def _collect(args):
    config = args.configs["dataset"]
    m = collect(config.transitions, args.out, seed=config.seed, workers=cap_workers(config.workers),
                episodes_per_chunk=config.episodes_per_chunk, progress=not args.quiet)
    counts = ", ".join(f"{k} {v}" for k, v in m["terminal_counts"].items())
    print(f"dataset {args.out}: {m['transitions']} transitions in {m['episodes']} episodes ({m['states']} states)\n"
          f"  endings: {counts}\n"
          f"  on disk: {m['bytes_on_disk'] / 1e6:.1f} MB; this run took {m['seconds']:.1f} s with {config.workers} "
          "worker(s)")
    return 0


# The learning commands import the learning layer (torch) when they run: `singlib --help`, `course`, `config` and
# the world's commands start without torch.

def _train_ae(args):
    from .training import train_autoencoder_on_dataset      # torch: see above

    config = args.configs["autoencoder"]
    report = train_autoencoder_on_dataset(args.dataset, args.out, ae_config=config, progress=not args.quiet,
                                          device=args.device, threads=args.ae_threads or "all")
    iou = ", ".join(f"{k} {v:.3f}" for k, v in report["iou_val"].items())
    print(f"autoencoder {args.out}: {report['images_train']} training / {report['images_val']} held-out images, "
          f"{report['seconds'] / 60:.1f} min\n  held-out IoU: {iou}\n"
          f"  dead latent units: {report['dead_units']} of {report['latent_dim']}")
    return 0


def _default_agent_folder(args) -> str:
    """runs/<policy>_seed<seed>: the policy from the reward, --method and --imitation (``singlib.agents.policy_of``)."""
    return f"runs/{run_name(_policy_of_args(args, args.reward), args.seed)}"


def _policy_of_args(args, reward: str) -> str:
    """The trained policy a train / train-all command makes for ``reward`` with its DDPG config's method and
    imitation (``build_configs``)."""
    config = args.configs["ddpg"]
    return policy_of(reward, config.method, config.imitation)


def _train(args):
    from .training import train_agent                       # torch: see above

    out = args.out or _default_agent_folder(args)   # set by main (_output_of)
    report = train_agent(args.dataset, args.autoencoder, args.reward, out, args.configs["ddpg"],
                         validation_scenes=args.validation_scenes, progress=not args.quiet, device=args.device,
                         compile_step=args.compile_step)
    print(f"agent {out}/actor.pt ({report['policy']}, seed {args.seed}): best validation success "
          f"{report['best_validation']:.3f} at epoch {report['best_epoch']}, {report['seconds'] / 60:.1f} min")
    return 0


def _train_all(args):
    from .training import train_many                        # torch: see above

    reports = train_many(args.dataset, args.autoencoder, args.out, rewards=tuple(args.rewards), seeds=tuple(args.seeds),
                         workers=cap_workers(args.workers, "slices"), ddpg=args.configs["ddpg"],
                         validation_scenes=args.validation_scenes, progress=not args.quiet, backend=args.backend,
                         address=args.address, device=args.device, threads=args.threads,
                         compile_step=args.compile_step)
    for r in reports:
        print(f"{r['policy']:7s} seed {r['seed']}: best validation {r['best_validation']:.3f} at epoch "
              f"{r['best_epoch']}, {r['seconds'] / 60:.1f} min")
    return 0


def _reproduce(args):
    if args.beyond and args.quick:
        raise ValueError("--beyond trains on the run's own dataset and autoencoder: it cannot go with --quick")
    # torch: see above
    from .beyond import run_beyond
    from .reproduce import ReproductionRun, reproduce       # torch

    config = args.configs["reproduction"]
    run = ReproductionRun(out=Path(args.out).resolve(), quick=args.quick,   # the agents record absolute paths
                          config=dataclasses.replace(config, workers=cap_workers(config.workers)),
                          dataset=args.configs["dataset"], autoencoder=args.configs["autoencoder"],
                          ddpg=args.configs["ddpg"], device=args.device, ae_threads=args.ae_threads or "all",
                          compile_step=args.compile_step)
    command = "singlib reproduce " + " ".join(sys.argv[2:])
    path = reproduce(run, command=command)
    print(path.read_text(encoding="utf-8"))
    print(f"wrote {path} and the figures in {Path(args.out) / 'figures'}")
    if args.beyond:
        beyond = run_beyond(run, command=command)
        print(beyond.read_text(encoding="utf-8"))
        print(f"wrote {beyond}")
    if args.ship and not args.quick:
        args.run, args.seed = args.out, run.seeds[0]
        _ship(args)
    return 0


def _ship(args):
    run = Path(args.run)
    agents = {p: run / "agents" / run_name(p, args.seed) for p in LEARNED_POLICIES}
    sizes = ship_models(run / "autoencoder.pt", {p: a / "actor.pt" for p, a in agents.items()},
                        logs={p: a / "log.csv" for p, a in agents.items()})
    print("shipped into singlib/models/: " + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in sizes.items()))
    return 0


# --- export-minari (self-contained: its options, handler and checks) -------------------------------------------

def _export_minari(args):
    if args.id is not None and not args.id.strip():
        print("singlib export-minari: --id is empty; give a Minari dataset id ([namespace/]name-v<version>) or "
              "leave --id out for the default", file=sys.stderr)
        return 2
    if (args.dataset is None) == (args.policy is None):
        print("singlib export-minari: give either --dataset DIR (random pushes) or --policy es|les (expert "
              "episodes)", file=sys.stderr)
        return 2
    try:
        if args.dataset is not None:
            exported = export_minari(args.dataset, args.id or RANDOM_PUSHES_ID, args.observation,
                                     args.autoencoder, root=args.root)
        else:
            exported = export_expert(args.policy, args.episodes, args.id, args.observation, args.autoencoder,
                                     root=args.root)
    except ImportError as error:
        print(f"singlib export-minari: {error}", file=sys.stderr)
        return 2
    print(f"Minari dataset {exported.spec.dataset_id}: {exported.total_episodes} episodes, {exported.total_steps} "
          f"steps, observations {args.observation}, at {exported.spec.data_path}")
    return 0


def _add_export_minari(command):
    em = command("export-minari", "write a dataset (or ES/LES episodes) as a local Minari dataset", _export_minari)
    em.add_argument("--dataset", default=None,
                    help="a folder written by `singlib collect` (random pushes; default: none)")
    em.add_argument("--policy", default=None, choices=("es", "les"),
                    help="instead of --dataset: run this heuristic on --episodes fresh scenes and export those "
                         "(default: none)")
    em.add_argument("--episodes", type=int, default=100, help="expert episodes with --policy (default: %(default)s)")
    em.add_argument("--observation", default="latent", choices=("latent", "image"),
                    help="latent: the actor's input (autoencoder latent + edges); image: the env's V image + edges "
                         "(default: %(default)s)")
    em.add_argument("--autoencoder", default=None,
                    help="a model written by `singlib train-ae`, for latent (default: the shipped autoencoder)")
    em.add_argument("--id", default=None, help="the Minari dataset id (default: singlib/random-pushes-v0, with "
                    "--policy singlib/<policy>-v0)")
    em.add_argument("--root", default=None, help="Minari's datasets folder (default: $MINARI_DATASETS_PATH, else "
                    "~/.minari/datasets)")


def _course(args):
    copy = install_course(args.folder, force=args.force)
    print(f"singlib course: {copy.summary()}")
    if importlib.util.find_spec("jupyterlab") is None:
        print("  JupyterLab is not installed in this environment: pip install \"singlib[course]\" (or open the "
              "notebooks in the Jupyter you have)")
    print(f"  open it with: jupyter lab {shlex.quote(str(args.folder))}")


def _config(args):
    for config_class in STAGE_CONFIGS:
        print(f"## {config_class.__name__}: {config_class.__doc__.splitlines()[0]}\n")
        print(config_class.describe() + "\n")
    print("## PRESETS: named DDPG schedules of `singlib reproduce --preset`\n")
    for name, changes in PRESETS.items():
        print(f"* `{name}`: " + (", ".join(f"{k} = {v}" for k, v in changes.items()) or "DDPGConfig's defaults"))
    print("\n## SHIFTS: shifted worlds of `singlib evaluate --shift NAME=LEVEL` (singlib.shifts)\n")
    print(describe_shifts())


# --- the parser: one function per group of commands ------------------------------------------------------------

def _add_quiet(parser, what: str = "progress bars"):
    parser.add_argument("--quiet", action="store_true", help=f"no {what}")


COMPILE_HELP = ("the agents' DDPG step written out by hand and compiled by torch.compile, once per process "
                "(singlib.compiled_step): the same arithmetic to float rounding, a few to ten per cent faster on the "
                "CPU after a first compile of tens of seconds; needs a C++ compiler (default: off, the eager step)")


def _add_compile(parser):
    parser.add_argument("--compile", action="store_true", dest="compile_step", help=COMPILE_HELP)


def _add_device(parser, what: str):
    parser.add_argument("--device", default="auto", choices=DEVICE_CHOICES,
                        help=f"where {what} runs: auto = a CUDA GPU if torch sees one, else the CPU "
                             "(default: %(default)s)")


def _add_command(sub, name: str, help_text: str, func) -> argparse.ArgumentParser:
    """A subcommand ``name`` that runs ``func(args)``; its description is ``help_text`` as a sentence."""
    command = sub.add_parser(name, help=help_text, description=help_text[0].upper() + help_text[1:] + ".")
    command.set_defaults(func=func)
    return command


def _add_world_commands(sub):
    """demo, bench, evaluate: the world and the policies, nothing trained."""
    demo = _add_command(sub, "demo", "run a few episodes and save a picture of every push", _demo)
    add_ranged(demo, "--episodes", SCENES_LIMIT, type=int, default=_default(run_demo, "episodes"),
               help="episodes to run (default: %(default)s)")
    add_ranged(demo, "--seed", SEED_RANGE, type=int, default=_default(run_demo, "seed"),
               help="seed of the first episode's scene (default: %(default)s)")
    demo.add_argument("--policy", default=_default(run_demo, "policy"), choices=HEURISTIC_POLICIES,
                      help="which policy pushes (default: %(default)s)")
    demo.add_argument("--out", default=_default(run_demo, "out"),
                      help="folder for demo_<policy>.png (default: %(default)s)")
    demo.add_argument("--gif", action="store_true", help="also write each episode as demo_<policy>_seed<S>.gif")

    bench = _add_command(sub, "bench", "time resets, pushes, raw physics and the empty space map", _bench)
    for name, text, valid in (("resets", "resets to time", SCENES_LIMIT),
                              ("pushes", "random pushes to time", SCENES_LIMIT),
                              ("seed", "seed of the first scene", SEED_RANGE)):
        add_ranged(bench, f"--{name}", valid, type=int, default=_default(run_benchmark, name),
                   help=f"{text} (default: %(default)s)")
    bench.add_argument("--json", action="store_true", help="also print the figures as JSON")
    _add_quiet(bench)

    ev = _add_command(sub, "evaluate", "run a policy on the fixed evaluation scenes and write JSON", _evaluate)
    ev.add_argument("--policy", required=True, choices=POLICY_NAMES, help="the policy to evaluate")
    add_ranged(ev, "--episodes", SCENES_LIMIT, type=int, default=REPRODUCTION.episodes,
               help="scenes, the same for every policy (default: %(default)s)")
    add_ranged(ev, "--seed", SEED_RANGE, type=int, default=REPRODUCTION.evaluation_seed,
               help="the scene set's seed (default: %(default)s, the code's)")
    ev.add_argument("--scenes", default="evaluation", choices=tuple(SCENE_SET_OFFSETS),
                    help="the scene set; validation scenes are never evaluation scenes (default: %(default)s)")
    add_ranged(ev, "--workers", WORKERS_RANGE, type=int, default=REPRODUCTION.workers,
               help="processes, at most the cores; the results do not depend on it (default: %(default)s)")
    ev.add_argument("--model", default=None,
                    help="a trained actor.pt for rl, rl-es, rl-les, trained with that policy's reward "
                         "(default: the shipped model)")
    ev.add_argument("--autoencoder", default=None,
                    help="the autoencoder the --model was trained with (default: the one its actor file records, "
                         "else the shipped one)")
    ev.add_argument("--out", default=None, help="JSON file for the results and every episode's record "
                    "(default: print only)")
    # --- shifted worlds (singlib.shifts): scene distributions and sensing errors
    ev.add_argument("--shift", action="append", default=None, metavar="NAME=LEVEL",
                    help="evaluate in a shifted world, e.g. obstacles=1.5 or flips=0.01; repeat to combine "
                         "(`singlib config` lists every shift and its levels; default: the paper's world)")
    _add_device(ev, "a learned policy's autoencoder and actor")
    _add_quiet(ev, "progress bar")
    _add_grade_policy(sub)


TIME_LIMIT_RANGE = Range(0, 3600, low_open=True, why="a sanity bound: an hour a call")
"""--action-time-limit and --load-time-limit of grade-policy, s."""


def _add_grade_policy(sub):
    """grade-policy: the instructor's mode of notebook 13 (singlib.grading)."""
    gp = _add_command(sub, "grade-policy", "grade a learner's policy class in its own process, which sees only "
                      "observations, on scenes nobody has seen", _grade_policy)
    gp.add_argument("file", metavar="FILE", help="the learner's .py file that defines the policy class")
    add_ranged(gp, "--scenes", SCENES_LIMIT, type=int, default=REPRODUCTION.episodes,
               help="grading scenes to play (default: %(default)s)")
    add_ranged(gp, "--seed-offset", SEED_RANGE, type=int, required=True, metavar="K",
               help="picks the grading scenes, in a range no other scene set uses; the same K gives the same "
                    "scenes: choose one the learners do not know")
    gp.add_argument("--policy-class", default=None, metavar="NAME",
                    help="the class to grade, made with no arguments (default: the one class FILE defines with "
                         "an act method)")
    add_ranged(gp, "--action-time-limit", TIME_LIMIT_RANGE, type=float, default=ACTION_TIME_LIMIT_S, metavar="S",
               help="seconds each reset() and act() call may take (default: %(default)s)")
    add_ranged(gp, "--load-time-limit", TIME_LIMIT_RANGE, type=float, default=LOAD_TIME_LIMIT_S, metavar="S",
               help="seconds the file's import and the policy's construction may take (default: %(default)s)")
    gp.add_argument("--out", default=None, help="JSON file for the grade and every episode's record "
                    "(default: print only)")
    _add_quiet(gp, "progress bar")


def _add_agent_options(parser):
    """The options of train and train-all: data, autoencoder, validation, the DDPG config."""
    parser.add_argument("--dataset", required=True, help="a folder written by `singlib collect`")
    parser.add_argument("--autoencoder", required=True, help="a model written by `singlib train-ae`")
    add_ranged(parser, "--validation-scenes", ReproductionConfig.field_range("validation_scenes"), type=int,
               default=REPRODUCTION.validation_scenes,
               help="validation scenes that pick the best epoch; 0: keep the last (default: %(default)s)")
    add_config_options(parser, DDPGConfig, skip=("seed",))        # the seed is --seed / --seeds
    _add_device(parser, "the agents train")
    _add_compile(parser)
    _add_quiet(parser)


def _add_learning_commands(sub):
    """collect, train-ae, train, train-all: the stages of the learned agents, one at a time."""
    co = _add_command(sub, "collect", "collect the offline dataset of random pushes (resumable)", _collect)
    co.add_argument("--out", required=True, help="dataset folder (manifest.json + chunk_*.npz)")
    add_config_options(co, DatasetConfig)
    _add_quiet(co, "progress bar")

    ae = _add_command(sub, "train-ae", "train the cross-entropy autoencoder on a dataset's visual states", _train_ae)
    ae.add_argument("--dataset", required=True, help="a folder written by `singlib collect`")
    ae.add_argument("--out", required=True, help="model file, e.g. runs/autoencoder.pt")
    add_config_options(ae, AutoencoderConfig, skip=("image_size",))
    add_ranged(ae, "--threads", AE_THREADS_RANGE, dest="ae_threads", type=int, default=0, help=AE_THREADS_HELP)
    _add_device(ae, "the autoencoder trains (on the CPU: every core)")
    _add_quiet(ae)

    tr = _add_command(sub, "train", "train one asymmetric DDPG agent offline (resumes from its last checkpoint)",
                      _train)
    tr.add_argument("--reward", required=True, choices=REWARD_SCHEMES,
                    help="sparse (RL), es (RL-ES) or les (RL-LES)")
    add_ranged(tr, "--seed", SEED_RANGE, type=int, default=DDPGConfig().seed,
               help="seeds the initial weights and the shuffles (default: %(default)s)")
    tr.add_argument("--out", default=None, help="checkpoint folder (default: runs/<policy>_seed<seed>)")
    _add_agent_options(tr)

    ta = _add_command(sub, "train-all", "train every (reward, seed) agent on worker processes (resumable)",
                      _train_all)
    ta.add_argument("--out", required=True, help="folder; each agent in <policy>_seed<seed>/")
    ta.add_argument("--rewards", nargs="+", default=list(REWARD_SCHEMES), choices=REWARD_SCHEMES,
                    help="reward schemes, each once (default: %(default)s)")
    add_ranged(ta, "--seeds", SEED_RANGE, nargs="+", type=int, default=list(REPRODUCTION.seeds),
               help="training seeds, each once (default: %(default)s)")
    add_ranged(ta, "--workers", WORKERS_RANGE, type=int, default=REPRODUCTION.workers,
               help="cores: the agents are planned into batched ensembles that keep this many busy to the "
                    "end, each in its own process or Ray task; at most the cores (default: %(default)s)")
    add_ranged(ta, "--threads", Range(1, 1024, integer=True), type=int, default=ENSEMBLE_THREADS,
               help="torch threads of each ensemble (default: %(default)s)")
    ta.add_argument("--backend", default=BACKENDS[0], choices=BACKENDS,
                    help="local processes, or Ray tasks (pip install 'singlib[cluster]'); the same weights either "
                         "way (default: %(default)s)")
    ta.add_argument("--address", default=None,
                    help="the Ray cluster's address, e.g. ray://head:10001 or auto (default: a local Ray instance); "
                         "--dataset, --autoencoder and --out must then be paths every node can read and write")
    _add_agent_options(ta)


def _add_run_commands(sub):
    """reproduce, ship, config: the whole paper, its models into the package, every constant."""
    rp = _add_command(sub, "reproduce", "the paper end to end: every figure and results.md (resumable)", _reproduce)
    rp.add_argument("--out", required=True, help="the run's folder; a second call resumes it")
    rp.add_argument("--quick", action="store_true",
                    help=f"the shipped models on {REPRODUCTION.quick_episodes} scenes: a few minutes")
    rp.add_argument("--ship", action="store_true", help="then ship the first seed's agents and the autoencoder")
    rp.add_argument("--beyond", action="store_true",
                    help="then the agents beyond the paper into OUT/beyond: behaviour cloning of ES and LES, and DDPG "
                         "regularised toward them with lambda chosen on the validation scenes (singlib.beyond; about "
                         "twice the agents stage)")
    add_config_options(rp, ReproductionConfig)
    add_config_options(rp, DatasetConfig, only=("transitions",))
    add_config_options(rp, AutoencoderConfig, only=("images", "epochs"), prefix="ae-")
    add_config_options(rp, DDPGConfig, only=("epochs", "batch_size"), defaults=PRESETS[REPRODUCTION.preset])
    _add_device(rp, "the autoencoder and the agents train")
    _add_compile(rp)
    add_ranged(rp, "--ae-threads", AE_THREADS_RANGE, type=int, default=0, help=AE_THREADS_HELP)

    sh = _add_command(sub, "ship", "copy a full run's autoencoder and seed-k actors into the package (float16)",
                      _ship)
    sh.add_argument("--run", required=True, help="the folder of `singlib reproduce --out`")
    add_ranged(sh, "--seed", SEED_RANGE, type=int, default=REPRODUCTION.seeds[0],
               help="which seed's agents to ship (default: %(default)s)")

    _add_command(sub, "config", "print every stage's constants with default, unit and source", _config)
    _add_export_minari(lambda name, help_text, func: _add_command(sub, name, help_text, func))
    course = _add_command(sub, "course", "copy the course's notebooks and solutions into a folder of yours", _course)
    course.add_argument("folder", nargs="?", default="singlib-course",
                        help="where the notebooks go; a second call refreshes the ones you have not edited "
                             "(default: %(default)s)")
    course.add_argument("--force", action="store_true",
                        help="also replace notebooks you edited (your versions are kept as <name>.edited.ipynb)")


COMMAND_GROUPS = (_add_world_commands, _add_learning_commands, _add_run_commands)
"""The functions that add the subcommands, in the order ``singlib --help`` lists them; a new group of
commands is one more function here."""


def build_parser() -> argparse.ArgumentParser:
    """The ``singlib`` parser: one subcommand per command, added by the functions of ``COMMAND_GROUPS``."""
    first, _, rest = __doc__.partition("\n\n")
    parser = argparse.ArgumentParser(prog="singlib", description=first.rstrip("."),
                                     epilog="commands:\n" + rest.strip("\n"),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add_commands in COMMAND_GROUPS:
        add_commands(sub)
    return parser


# --- before any work: numbers, configs, paths, the output lock ----------------------------------------------------

OUTPUTS = {"evaluate": (False, "evaluation results"), "train-ae": (False, "autoencoder"),
           "collect": (True, "dataset"), "train": (True, "agent's checkpoints"), "train-all": (True, "agents"),
           "reproduce": (True, "reproduction"), "demo": (True, "demo pictures"), "grade-policy": (False, "grade")}
"""What each command writes at its --out: (a folder?, what it is), checked and locked before any work starts."""
RESUMABLE = ("collect", "train", "train-all", "reproduce")
"""The commands that resume where an interrupted run of the same command stopped."""
PATH_OPTIONS = ("dataset", "autoencoder", "model")
"""Options naming input files that runs record (an actor records its autoencoder): made absolute, so that the
record still finds them from another folder."""


def build_configs(args) -> dict:
    """The configs a command uses, each built once, now, from its defaults and the options given: {'dataset',
    'autoencoder', 'reproduction', 'ddpg'}, those the command has. A field outside its range, an impossible
    combination, or agents that together cannot fit in memory (``config.check_training_memory``, on the default
    data's sizes) is a ValueError before anything is loaded or written. train's DDPG config has its --seed;
    train-all's and reproduce's is every agent's, each with its own seed (``singlib.training.Member.config``)."""
    configs = {}
    if args.command in ("collect", "reproduce"):
        configs["dataset"] = config_from_args(DatasetConfig, args)
    if args.command == "train-ae":
        configs["autoencoder"] = config_from_args(AutoencoderConfig, args)
    if args.command == "reproduce":
        configs["reproduction"] = config_from_args(ReproductionConfig, args)
        configs["autoencoder"] = config_from_args(AutoencoderConfig, args, prefix="ae-")
    if args.command in ("train", "train-all", "reproduce"):
        preset = configs["reproduction"].ddpg_overrides() if args.command == "reproduce" else {}
        configs["ddpg"] = DDPGConfig(**{**preset, **config_changes(DDPGConfig, args)})   # train's has its --seed
        agents = 1                                           # train: one; the others: all of them, at worst at once
        if args.command == "train-all":
            agents = len(args.rewards) * len(args.seeds)
        elif args.command == "reproduce":
            agents = len(LEARNED_POLICIES) * len(configs["reproduction"].seeds)
        check_training_memory(configs["ddpg"], agents)
    return configs


def _output_of(args) -> tuple[Path, bool, str] | None:
    """(path, a folder?, what it is) that the command writes, or None."""
    if args.command == "ship":
        return MODEL_DIR, True, "shipped models"
    if args.command == "train" and not args.out:
        args.out = _default_agent_folder(args)
    if getattr(args, "out", None) and args.command in OUTPUTS:
        folder, kind = OUTPUTS[args.command]
        return Path(args.out), folder, kind
    return None


def _locks(args) -> contextlib.ExitStack:
    """The output locks of a command (``singlib.files.output_lock``), taken now: its --out, and for train-all
    every agent folder it writes (so that a `singlib train` into one of them is refused too)."""
    stack = contextlib.ExitStack()
    output = _output_of(args)
    try:
        if output is not None:
            path, folder, kind = output
            check_writable(path, kind, folder=folder)
            stack.enter_context(output_lock(path, kind, folder=folder))
        if args.command == "train-all":
            for policy in dict.fromkeys(_policy_of_args(args, r) for r in args.rewards):
                for seed in args.seeds:
                    stack.enter_context(output_lock(Path(args.out) / run_name(policy, seed),
                                                    "agent's checkpoints", folder=True))
    except BaseException:
        stack.close()
        raise
    return stack


class Terminated(KeyboardInterrupt):
    """SIGTERM (a polite kill, e.g. from a scheduler): handled like Ctrl-C, so the same one line is printed."""


def _raise_terminated(signum, frame):
    raise Terminated()


def _interrupted_line(command: str) -> str:
    how = ("the same command resumes where it stopped" if command in RESUMABLE
           else "run the same command again to start it over")
    return f"singlib {command}: interrupted; every file already written is complete and kept ({how})"


def main(argv=None) -> int:
    """Run ``singlib ARGS``; returns the exit status: 0 done, 1 a disk or path problem, 2 bad input,
    130 Ctrl-C, 143 SIGTERM. Every error is one line on stderr."""
    for stream in (sys.stdout, sys.stderr):     # a console that cannot show a character (Windows' cp1252): \\u...
        with contextlib.suppress(AttributeError, ValueError):
            stream.reconfigure(errors="backslashreplace")
    args = build_parser().parse_args(argv)
    try:
        previous_sigterm = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:                          # not the main thread (main() called from a thread)
        previous_sigterm = None
    try:
        check_numbers(args)
        args.configs = build_configs(args)
        for name in PATH_OPTIONS:
            if getattr(args, name, None):
                setattr(args, name, str(Path(getattr(args, name)).resolve()))
        with _locks(args):
            return args.func(args) or 0
    except ModuleNotFoundError as error:
        if (error.name or "").split(".")[0] != "torch":
            raise
        print(f"singlib {args.command}: needs torch, which is not installed here: install it first "
              "(`pip install \"torch>=2.4\"`, see the README's Install)", file=sys.stderr)
        return 1
    except (FileNotFoundError, FileExistsError, NotADirectoryError, ValueError) as error:   # bad input: one line
        message = describe_os_error(error) if isinstance(error, OSError) else str(error)
        print(f"singlib {args.command}: {message}", file=sys.stderr)
        return 2
    except OSError as error:                           # a disk, permission, path or lock problem: one line naming it
        print(f"singlib {args.command}: {describe_os_error(error)}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"singlib {args.command}: out of memory; use smaller numbers (fewer episodes, transitions, images or "
              "scenes, a smaller batch)", file=sys.stderr)
        return 1
    except KeyboardInterrupt as interrupt:
        print(_interrupted_line(args.command), file=sys.stderr)
        return 143 if isinstance(interrupt, Terminated) else 130
    finally:
        if previous_sigterm is not None:
            signal.signal(signal.SIGTERM, previous_sigterm)


if __name__ == "__main__":
    sys.exit(main())
