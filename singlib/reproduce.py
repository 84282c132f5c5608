"""``singlib reproduce``: the paper end to end, stage by stage, each stage skipping work already done.

Stages of the full run (``--quick`` skips the first three and uses the shipped models on fewer scenes; its
stages are numbered 1-4):

1. collect the dataset of random pushes;
2. train the autoencoder;
3. train RL, RL-ES, RL-LES for every seed, as batched ensembles on the cores (``training.train_many``);
4. evaluate ES, LES and every agent on the evaluation scenes, each agent twice: its best checkpoint (the epoch
   of best success on the validation scenes) and its last epoch;
5. the decision-similarity analysis;
6. every figure of the paper;
7. ``results.md``: paper vs ours, with intervals, the deviations and the time of every stage.

Every stage says when it starts and ends, and the long ones show a progress bar (``progress=False``: silent).
"""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
from tqdm.auto import tqdm

from . import figures
from .agents import LEARNED_POLICIES, make_policy, run_name, shipped_model
from .ddpg_training import load_actor
from .autoencoder import load_autoencoder
from .compiled_step import check_compilable
from .config import PRESETS, AutoencoderConfig, DatasetConfig, DDPGConfig, ReproductionConfig, __version__
from .dataset import collect
from .env import SingulationEnv
from .evaluation import (
    aggregate,
    compare_methods,
    evaluate,
    evaluation_pool,
    load_results,
    progress_file,
    save_results,
)
from .files import atomic_write_text, check_writable, json_text, read_json, results_root
from .similarity import HEURISTICS, similarity_analysis
from .stats import p_value_text
from .training import train_autoencoder_on_dataset, train_many

PAPER = {"es": (97.9, None, None), "les": (98.8, None, None), "rl": (89.1, 2.67, 1.31),
         "rl-es": (94.8, 4.08, 2.73), "rl-les": (92.3, 3.67, 2.39)}
"""The paper's success %, mean and std of pushes."""


@dataclass
class ReproductionRun:
    """One ``singlib reproduce`` run: its folder, the configs of its stages, and the time of every stage so far.

    The sizes are the stages' own configs (``singlib.config``); ``ddpg`` is the DDPG config every agent shares
    (default: the reproduction config's preset, the paper's schedule unless it names another; each agent's seed,
    method and imitation are its own). ``quick`` uses the shipped models on ``config.quick_episodes`` scenes.
    """

    out: Path
    quick: bool = False
    config: ReproductionConfig = field(default_factory=ReproductionConfig)
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    autoencoder: AutoencoderConfig = field(default_factory=AutoencoderConfig)
    ddpg: DDPGConfig | None = None
    progress: bool = True
    device: str = "cpu"
    """Where the autoencoder and the agents train: 'cpu', 'cuda' or 'auto' (``singlib.device``)."""
    ae_threads: int | str = "all"
    """Torch threads of the autoencoder stage: 'all' (every core: the stage runs alone) or a number."""
    compile_step: bool = False
    """The agents' DDPG step compiled (``singlib.compiled_step``, ``--compile``): the same arithmetic to rounding."""
    timings: dict = field(default_factory=dict)

    @property
    def stages(self) -> tuple[str, ...]:
        """The stages this run goes through, in order (a stage's number is its place here, from 1)."""
        learning = () if self.quick else ("collect", "autoencoder", "agents")
        return (*learning, "evaluate", "similarity", "figures", "results.md")

    def stage_key(self, name: str) -> str:
        """'<number> <name>', e.g. '4 evaluate' in the full run and '1 evaluate' in the quick one."""
        return f"{self.stages.index(name) + 1} {name}"

    @property
    def episodes(self) -> int:
        """Evaluation scenes of every policy."""
        return self.config.quick_episodes if self.quick else self.config.episodes

    @property
    def seeds(self) -> tuple:
        return self.config.seeds

    @property
    def workers(self) -> int:
        return self.config.workers

    def __post_init__(self):
        if self.ddpg is None:
            self.ddpg = DDPGConfig(**self.config.ddpg_overrides())


TIMING_INTERVAL = 30.0
"""Seconds between two saves of a running stage's time so far (a run stopped mid-stage keeps what it spent)."""


RECOMPUTED_STAGES = ("similarity", "figures", "results.md")
"""Stages that redo all their work on every call (nothing of theirs is kept): a resumed run records the time of its
last call, not the sum over calls, so that resuming a finished run (e.g. for ``--beyond``) leaves its times as they
were."""


def timed(timings: dict, key: str, save, work, accumulate: bool = True):
    """Run ``work()`` and return what it returns; its wall time goes into ``timings[key]``, then ``save()`` writes it.

    The time is added to what ``timings[key]`` held (``accumulate``: a stage interrupted and resumed counts both
    calls) or replaces it. While the work runs, its time so far is saved every TIMING_INTERVAL seconds, so that a
    run stopped in the middle of a long stage (the agents) still counts the time spent before the stop.
    """
    start = time.perf_counter()
    before = timings.get(key, 0.0) if accumulate else 0.0
    stop = threading.Event()

    def save_progress():
        while not stop.wait(TIMING_INTERVAL):
            timings[key] = before + time.perf_counter() - start
            save()

    saver = threading.Thread(target=save_progress, daemon=True)
    saver.start()
    try:
        return work()
    finally:
        stop.set()
        saver.join()
        timings[key] = before + time.perf_counter() - start
        save()


def _stage(settings: ReproductionRun, name: str, work, what: str = ""):
    """Run one stage, saying when it starts and ends; add its wall time to out/timings.json (kept on resume; a
    ``RECOMPUTED_STAGES`` stage records this call's time alone)."""
    key = settings.stage_key(name)
    number = f"{key.split()[0]}/{len(settings.stages)}"
    print(f"[reproduce] stage {number}: {what or name} ...", flush=True)
    start = time.perf_counter()
    result = timed(settings.timings, key, lambda: _save_timings(settings), work,
                   accumulate=name not in RECOMPUTED_STAGES)
    print(f"[reproduce] stage {number}: {name} done in {(time.perf_counter() - start) / 60:.1f} min", flush=True)
    return result


def stage_number(key: str) -> int:
    """The number of a timings key ('4 evaluate' -> 4): stages are listed in their order, however they were run."""
    return int(key.split()[0])


def _save_timings(settings: ReproductionRun):
    ordered = {key: settings.timings[key] for key in sorted(settings.timings, key=stage_number)}
    atomic_write_text(settings.out / "timings.json", json_text(ordered, indent=1), digest=True)


def _load_timings(settings: ReproductionRun):
    path = settings.out / "timings.json"
    if path.exists() and not settings.quick:
        settings.timings.update(read_json(path, "stage timings", "delete it (the times are then counted anew)"))


CHECKPOINTS = ("best", "last")
"""best: the epoch of best validation success (actor.pt); last: the final epoch's weights (actor_last.pt)."""


def evaluation_file(evaluations: Path, policy: str, seed_index: int | None = None, checkpoint: str = "best") -> Path:
    """Where a run keeps one evaluation: es.json, rl-es_0.json (best checkpoint), rl-es_0_last.json (last epoch).

    seed_index: the position of the seed in the run's seed list (None for a heuristic)."""
    if checkpoint not in CHECKPOINTS:
        raise ValueError(f"checkpoint must be one of {CHECKPOINTS}, got {checkpoint!r}")
    if seed_index is None:
        return Path(evaluations) / f"{policy}.json"
    return Path(evaluations) / f"{policy}_{seed_index}{'_last' if checkpoint == 'last' else ''}.json"


def load_evaluations(evaluations, checkpoint: str = "best", policies=(*HEURISTICS, *LEARNED_POLICIES)) -> dict:
    """{policy: [results dict per seed, in seed order]} of a run's evaluations folder (``evaluation_file``'s names),
    each checked against its digest. A heuristic has one entry; with checkpoint='last' heuristics are left out.
    One-line FileNotFoundError when the folder holds nothing for a policy."""
    evaluations = Path(evaluations)
    out = {}
    for policy in policies:
        if policy in HEURISTICS:
            if checkpoint == "best":
                out[policy] = [load_results(evaluation_file(evaluations, policy))]
            continue
        files = []
        while evaluation_file(evaluations, policy, len(files), checkpoint).is_file():
            files.append(evaluation_file(evaluations, policy, len(files), checkpoint))
        if not files:
            raise FileNotFoundError(f"no {checkpoint} evaluations of {policy} in {evaluations} "
                                    f"(expected {evaluation_file(evaluations, policy, 0, checkpoint).name})")
        out[policy] = [load_results(f) for f in files]
    return out


def evaluate_cached(path: Path, policy: str, settings: ReproductionRun, model=None, pool=None) -> dict:
    """``policy``'s evaluation on the run's scenes, read from ``path`` when it holds this very evaluation (the same
    episodes and model), else evaluated and saved there (on ``pool``, an ``evaluation_pool``, when given)."""
    if path.exists():
        try:
            results = load_results(path)
        except ValueError as error:            # a corrupt record of an earlier run: evaluate again
            print(f"[reproduce] {error}: evaluating again", flush=True)
        else:
            if results["episodes"] == settings.episodes and results.get("model") == (str(model) if model else None):
                return results
    results = evaluate(policy, episodes=settings.episodes, seed=settings.config.evaluation_seed,
                       workers=settings.workers, model=str(model) if model else None, progress=settings.progress,
                       device=settings.device, pool=pool, keep_progress=progress_file(path))
    save_results(results, path)
    return results


def _table_row(name, agg, paper):
    lo, hi = agg["success_ci"]
    seeds = ""
    if agg.get("seeds", 1) > 1:
        seeds = f" (seeds: {', '.join(f'{100 * s:.1f}' for s in agg['success_per_seed'])})"
    p = paper.get(name, (None, None, None))
    fmt = lambda v: "–" if v is None else f"{v}"  # noqa: E731
    return (f"| {name.upper()} | {fmt(p[0])} | {100 * agg['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"
            f"{seeds} | {fmt(p[1])} | {agg['mean_pushes']:.2f} | {fmt(p[2])} | {agg['std_pushes']:.2f} | "
            f"{100 * agg['fell_rate']:.1f} |")


def paper_table(aggregates: dict) -> str:
    """The paper's table beside ours, in Markdown: one row per policy of ``aggregates`` (``aggregate`` dicts).

    Success % with its pooled Wilson interval (and the per-seed rates), pushes (mean, std over successful
    episodes) and the share of episodes in which the target fell.
    """
    lines = ["| policy | paper success % | ours: success % [95 % CI] | paper mean #pushes | ours | paper std "
             "| ours | ours: fell % |", "|---|---|---|---|---|---|---|---|"]
    lines += [_table_row(name, aggregates[name], PAPER) for name in PAPER if name in aggregates]
    return "\n".join(lines)


SHAPED = ("rl-es", "rl-les")
"""The shaped rewards' policies, each compared with RL (the sparse reward)."""


def shaping_answer(runs: dict, checkpoint: str) -> list[str]:
    """Does shaping train better agents? RL-ES - RL and RL-LES - RL over training seeds (``compare_methods``):
    Markdown bullets, ``checkpoint`` ('best' or 'last') naming which weights the evaluations ``runs``
    ({policy: [results per seed]}) are of. Empty when a side has fewer than two seeds: one agent a side is no
    evidence about a training method (docs/evidence.md)."""
    lines = []
    for shaped in SHAPED:
        if shaped not in runs or "rl" not in runs or min(len(runs[shaped]), len(runs["rl"])) < 2:
            continue
        c = compare_methods(runs[shaped], runs["rl"])
        lines.append(f"* {checkpoint}: {shaped.upper()} − RL = {100 * c['difference']:+.1f} points, 95 % CI "
                     f"[{100 * c['ci'][0]:+.1f}, {100 * c['ci'][1]:+.1f}] (two-level bootstrap: seeds, then scenes); "
                     f"Welch's t-test over training seeds ({c['seeds_a']} vs {c['seeds_b']}) p = "
                     f"{p_value_text(c['p_seeds'])}; probability of improvement {c['probability_of_improvement']:.2f}")
    return lines


def smoke_check_lines(aggregates: dict) -> list[str]:
    """The quick run's own differences, one shipped agent a side, stated as a smoke check with no test."""
    rate = {p: aggregates[p]["success_rate"] for p in ("rl", *SHAPED) if p in aggregates}
    parts = [f"{shaped.upper()} − RL = {100 * (rate[shaped] - rate['rl']):+.1f}" for shaped in SHAPED
             if shaped in rate and "rl" in rate]
    return [f"On these scenes: {', '.join(parts)} points. One shipped agent a side: these differences show that the "
            "pipeline runs and the agents push; they are not evidence about shaping (another training seed moves an "
            "agent by several points), so no p-value is given."] if parts else []


def full_run_answer(records: Path | None = None) -> list[str]:
    """The committed full run's answer to "does shaping help?" (results/paper's evaluations, every seed), for the
    quick run to show beside its smoke check. Empty, with a line saying so, where the records are missing."""
    evaluations = (records or results_root() / "paper") / "evaluations"
    try:
        best, last = (load_evaluations(evaluations, c, LEARNED_POLICIES) for c in ("best", "last"))
    except (FileNotFoundError, ValueError) as error:
        return [f"(The full run's records could not be read: {error}.)"]
    seeds = ", ".join(f"{policy.upper()} {len(runs)}" for policy, runs in best.items())
    return [f"The committed full run (`results/paper`, 200 scenes; training seeds: {seeds}):", "",
            *shaping_answer(best, "best"), *shaping_answer(last, "last")]


def _training_text(settings: ReproductionRun) -> tuple[str, str]:
    """(the learned policies' DDPG schedule, how their checkpoint was chosen), as the run really had them: the
    shipped agents' own files in the quick run, the run's configs otherwise."""
    if settings.quick:
        _, config, extra = load_actor(shipped_model("rl"))
        scenes = extra.get("validation_scenes")
        return (f"DDPG batch {config.batch_size} and {config.epochs} epochs (the shipped agents)",
                f"the best checkpoint on {scenes} validation scenes" if scenes else "their shipped checkpoint")
    return (f"DDPG batch {settings.ddpg.batch_size} and {settings.ddpg.epochs} epochs (preset "
            f"{settings.config.preset!r})", f"the best checkpoint on {settings.config.validation_scenes} validation "
            "scenes")


def write_results_md(settings: ReproductionRun, runs: dict, similarity: dict, command: str,
                     last_runs: dict | None = None) -> Path:
    """results.md from the evaluations ({policy: [results per seed]}, best checkpoints, then ``last_runs``): the
    paper's table beside ours, the shaping answer over training seeds (the quick run: its own numbers as a smoke
    check beside the committed full run's answer), the similarity result, the deviations and the timings."""
    aggregates = {p: aggregate(r) for p, r in runs.items()}
    last_aggregates = {p: aggregate(r) for p, r in (last_runs or {}).items()}
    title = "quick run (a smoke check of the shipped agents)" if settings.quick else "full run"
    lines = [f"# singlib reproduction of Kiatos et al. — {title}", "",
             f"Command: `{command}` · singlib {__version__}", "",
             f"{settings.episodes} evaluation scenes (seed {settings.config.evaluation_seed}), T_max = 15. "
             "Learned policies: "
             + ("the shipped agents (seed 0)." if settings.quick
                else f"seeds {list(settings.seeds)}, mean over seeds."),
             "", paper_table(aggregates)]
    schedule, selection = _training_text(settings)
    lines += ["", "The CI is a Wilson interval over all episodes of the policy (pooled over seeds); the per-seed "
              "rates follow in brackets. Pushes: mean and standard deviation over successful episodes. Learned "
              f"policies: {selection} (disjoint from the evaluation scenes), trained with {schedule}.", ""]
    if last_aggregates:
        lines += ["### The last epoch's weights (no checkpoint selection)", "", paper_table(last_aggregates), ""]
    paper_claim = "Paper: RL-ES − RL = +5.7, RL-LES − RL = +3.2 points (one agent a side)."
    if settings.quick:
        lines += ["## Smoke check (not an answer)", "", *smoke_check_lines(aggregates), "",
                  "## Does shaping help? The full run's answer", "", *full_run_answer(), "", paper_claim, ""]
    else:
        shaping = shaping_answer(runs, "best") + shaping_answer(last_runs or {}, "last")
        if shaping:
            lines += ["## Does shaping help?", "", *shaping, "", paper_claim, ""]
    tests = similarity.get("tests", {})
    if "rl_les_minus_rl_es" in tests:
        d = tests["rl_les_minus_rl_es"]
        per = similarity["per_push"]
        lines += ["## Decision similarity", "",
                  "| errors (per push) | mean e | fraction e < 0.2 |", "|---|---|---|"]
        for key, s in per.items():
            lines.append(f"| {key.replace('_vs_', ' vs ').upper()} | {s['mean']:.3f} | {s['fraction_below']:.2f} |")
        verdict = ("closer to LES than to ES" if d["ci"][1] < 0 else "closer to ES than to LES" if d["ci"][0] > 0
                   else "not distinguishably closer to either")
        lines += ["", f"mean e(RL, LES) − mean e(RL, ES) = {d['difference']:+.3f}, 95 % bootstrap CI "
                  f"[{d['ci'][0]:+.3f}, {d['ci'][1]:+.3f}] (episodes resampled): RL's pushes are **{verdict}** "
                  f"(paper: closer to LES). Per seed: "
                  + ", ".join(f"{v:+.3f}" for v in tests.get("rl_les_minus_rl_es_per_seed", [])) + ".", ""]
    lines += ["## Time", "", "| stage | minutes |", "|---|---|"]
    lines += [f"| {k} | {settings.timings[k] / 60:.1f} |" for k in sorted(settings.timings, key=stage_number)]
    lines += [f"| total | {sum(settings.timings.values()) / 60:.1f} |", "",
              "## Deviations from the paper and the authors' code", "",
              "See `environment.md` (the world, the heuristics, the evaluation, and its Learning section: the dataset, "
              "the autoencoder, DDPG); the most important: a 2D pymunk world instead of PyBullet; p2 = target centre "
              "+ d u (the code); one push-distance range 0.02-0.10 m; the conventional polyak direction; success over "
              f"all episodes; model selection on validation scenes; {schedule} (the paper's: 32 and 50)."]
    path = settings.out / "results.md"
    atomic_write_text(path, "\n".join(lines) + "\n", digest=True)
    return path


def make_figures(out: Path, results: dict, errors: dict, autoencoder_path=None, policies_for_transitions=None,
                 save: bool = True, progress: bool = False, training_logs: dict | None = None,
                 validation_scenes: int | None = None) -> list[str]:
    """Every figure of the paper into out/ (PNG and PDF), with a bar if ``progress``. Returns the names made.

    training_logs: {policy: [log.csv per seed]} adds the agents' validation curves (validation_curves), drawn with
    the standard error of ``validation_scenes`` scenes."""
    _, info = SingulationEnv().reset(seed=4)
    makers = {
        "environment": figures.environment_figure,
        "visual_state": lambda: figures.visual_state_figure(autoencoder_path=autoencoder_path),
        "empty_space_map": lambda: figures.empty_space_map_figure(info["visual_state"]),
        "global_vs_local": lambda: figures.global_vs_local_figure(info["visual_state"]),
        "success": lambda: figures.success_figure([r for runs in results.values() for r in runs],
                                                  paper={k: (v[0], v[1]) for k, v in PAPER.items()}),
        "error_distribution": lambda: figures.error_distribution_figure(errors),
    }
    if policies_for_transitions:
        makers["transitions"] = lambda: figures.transitions_figure(4, policies_for_transitions)
    if training_logs:
        makers["validation_curves"] = lambda: figures.validation_curves_figure(training_logs, validation_scenes)
    bar = tqdm(makers.items(), desc="figures", unit="figure", disable=not progress)
    for name, make in bar:
        bar.set_postfix_str(name)
        fig = make()
        if save:
            figures.save_figure(fig, name, out)
        plt.close(fig)
    return list(makers)


RUN_FIGURES = ("success", "error_distribution", "validation_curves")
"""The figures of a run that its evaluations and its agents' logs decide (the others draw the world and the
heuristics, the same for every run)."""


def redraw_run_figures(out: Path, figures_out: Path) -> list[Path]:
    """The ``RUN_FIGURES`` of a finished full run drawn again from its records into ``figures_out`` (PNG and PDF),
    as its figures stage draws them: the evaluations of every seed (out/evaluations), the decision errors of its
    similarity analysis and each agent's validation log (out/agents/<policy>_seed<k>/log.csv). For seeds added
    after the run ended (``experiments/more_seeds.py``). Returns the files written."""
    out = Path(out)
    best = load_evaluations(out / "evaluations", "best")
    _, errors = similarity_analysis(best)
    logs = {policy: [out / "agents" / run_name(policy, seed) / "log.csv" for seed in trained_seeds(best[policy])]
            for policy in LEARNED_POLICIES}
    report = read_json(out / "agents" / run_name("rl", trained_seeds(best["rl"])[0]) / "report.json",
                       "agent report")
    makers = {
        "success": lambda: figures.success_figure([r for runs in best.values() for r in runs],
                                                  paper={k: (v[0], v[1]) for k, v in PAPER.items()}),
        "error_distribution": lambda: figures.error_distribution_figure(errors),
        "validation_curves": lambda: figures.validation_curves_figure(logs, report["validation_scenes"]),
    }
    written = []
    for name in RUN_FIGURES:
        fig = makers[name]()
        written += figures.save_figure(fig, name, figures_out)
        plt.close(fig)
    return written


def trained_seeds(runs: list[dict]) -> list[int]:
    """The training seed of each evaluation of one policy, read from its model's folder name (``..._seed3/``)."""
    seeds = []
    for r in runs:
        found = re.search(r"_seed(\d+)", str(r.get("model") or ""))
        if not found:
            raise ValueError(f"the evaluation of {r['policy']} names no agent folder with its seed: {r.get('model')}")
        seeds.append(int(found.group(1)))
    return seeds


def write_run_records(out: Path, command: str) -> Path:
    """A finished full run's records written again from its evaluations alone (no training, no episodes):
    aggregates.json, aggregates_last.json, similarity.json and results.md; the figures are left as they are.

    For a run whose evaluations changed after it ended: seeds added by ``experiments/more_seeds.py``, or a new
    statistic. The seeds are read from the evaluations' model paths. Returns the path of results.md."""
    out = Path(out)
    best = load_evaluations(out / "evaluations", "best")
    try:
        last = load_evaluations(out / "evaluations", "last", LEARNED_POLICIES)
    except FileNotFoundError:                       # a run evaluated at its best checkpoints only
        last = {}
    seeds = trained_seeds(best["rl"])
    agent = out / "agents" / run_name("rl", seeds[0])
    trained = read_json(agent / "config.json", "agent config")["config"]
    validation_scenes = read_json(agent / "report.json", "agent report")["validation_scenes"]
    schedule = {k: trained[k] for k in ("epochs", "batch_size")}
    defaults = DDPGConfig().to_dict()
    preset = next((name for name, changes in PRESETS.items()
                   if all({**defaults, **changes}[k] == v for k, v in schedule.items())), "paper")
    settings = ReproductionRun(out=out, progress=False, config=ReproductionConfig(
        seeds=tuple(seeds), preset=preset, validation_scenes=validation_scenes),
                               ddpg=DDPGConfig(**schedule))
    _load_timings(settings)
    similarity, _ = similarity_analysis(best)
    atomic_write_text(out / "similarity.json", json_text(similarity, indent=1), digest=True)
    atomic_write_text(out / "aggregates.json", json_text({p: aggregate(r) for p, r in best.items()}, indent=1),
                      digest=True)
    if last:
        atomic_write_text(out / "aggregates_last.json", json_text({p: aggregate(r) for p, r in last.items()},
                                                                   indent=1), digest=True)
    return write_results_md(settings, best, similarity, command, last)


def reproduce(settings: ReproductionRun, command: str = "singlib reproduce") -> Path:
    """Run every stage into settings.out; returns the path of results.md."""
    out = check_writable(settings.out, "reproduction", folder=True)
    if settings.compile_step and not settings.quick:
        check_compilable(settings.device)                 # before the stages, not when the agents stage begins
    out.mkdir(parents=True, exist_ok=True)
    _load_timings(settings)
    if settings.quick:
        models = {p: [shipped_model(p)] for p in LEARNED_POLICIES}
        last_models = {}                                  # the shipped actors are best checkpoints only
        training_logs = None                              # the quick run draws no validation curves
        ae_path = shipped_model("autoencoder")
    else:
        data, ae_path, agents = out / "dataset", out / "autoencoder.pt", out / "agents"
        manifest = data / "manifest.json"
        if manifest.exists() and settings.stage_key("collect") not in settings.timings:
            # Collected before this run (e.g. by `singlib collect`): count the time its manifest records.
            settings.timings[settings.stage_key("collect")] = float(
                read_json(manifest, "dataset manifest").get("seconds", 0.0))
        _stage(settings, "collect", lambda: collect(settings.dataset.transitions, data, seed=settings.dataset.seed,
                                                    workers=settings.workers,
                                                    episodes_per_chunk=settings.dataset.episodes_per_chunk,
                                                    progress=settings.progress),
               f"collect {settings.dataset.transitions} random pushes")
        if not ae_path.exists():
            _stage(settings, "autoencoder", lambda: train_autoencoder_on_dataset(
                data, ae_path, ae_config=settings.autoencoder, progress=settings.progress, device=settings.device,
                threads=settings.ae_threads), f"train the autoencoder ({settings.autoencoder.epochs} epochs)")
        elif settings.stage_key("autoencoder") not in settings.timings:
            # Trained before this run (e.g. by `singlib train-ae`): count the time its file records.
            settings.timings[settings.stage_key("autoencoder")] = float(
                load_autoencoder(ae_path).extra.get("seconds", 0.0))
            _save_timings(settings)
        _stage(settings, "agents", lambda: train_many(data, ae_path, agents, seeds=settings.seeds,
                                                      workers=settings.workers, progress=settings.progress,
                                                      ddpg=settings.ddpg,
                                                      validation_scenes=settings.config.validation_scenes,
                                                      device=settings.device,
                                                      compile_step=settings.compile_step),
               f"train {len(LEARNED_POLICIES) * len(settings.seeds)} agents ({settings.ddpg.epochs} epochs each)")
        runs = {p: [agents / run_name(p, s) for s in settings.seeds] for p in LEARNED_POLICIES}  # one folder an agent
        models = {p: [run / "actor.pt" for run in folders] for p, folders in runs.items()}
        last_models = {p: [run / "actor_last.pt" for run in folders] for p, folders in runs.items()}
        training_logs = {p: [run / "log.csv" for run in folders] for p, folders in runs.items()}

    evaluations = out / "evaluations"
    evaluations.mkdir(exist_ok=True)

    def evaluate_all():
        with evaluation_pool(settings.workers) as pool:
            results = {h: [evaluate_cached(evaluation_file(evaluations, h), h, settings, pool=pool)]
                       for h in HEURISTICS}
            for policy, paths in models.items():
                results[policy] = [evaluate_cached(evaluation_file(evaluations, policy, k), policy, settings,
                                                   model=path, pool=pool) for k, path in enumerate(paths)]
            last = {policy: [evaluate_cached(evaluation_file(evaluations, policy, k, "last"), policy, settings,
                                              model=path, pool=pool)
                             for k, path in enumerate(paths)] for policy, paths in last_models.items()}
        return results, last

    results, last_results = _stage(settings, "evaluate", evaluate_all,
                                   f"evaluate ES, LES and {sum(map(len, models.values()))} agents on "
                                   f"{settings.episodes} scenes")
    aggregates = {p: aggregate(runs) for p, runs in results.items()}
    last_aggregates = {p: aggregate(runs) for p, runs in last_results.items()}
    similarity, errors = _stage(settings, "similarity", lambda: similarity_analysis(results), "decision similarity")
    atomic_write_text(out / "similarity.json", json_text(similarity, indent=1), digest=True)
    atomic_write_text(out / "aggregates.json", json_text(aggregates, indent=1), digest=True)
    if last_aggregates:
        atomic_write_text(out / "aggregates_last.json", json_text(last_aggregates, indent=1), digest=True)
    transitions = {"es": make_policy("es"), "les": make_policy("les")}
    for policy in LEARNED_POLICIES:
        transitions[policy] = make_policy(policy, model=str(models[policy][0]))
    _stage(settings, "figures",
           lambda: make_figures(out / "figures", results, errors, ae_path, transitions, progress=settings.progress,
                                training_logs=training_logs, validation_scenes=settings.config.validation_scenes),
           "every figure of the paper")
    return _stage(settings, "results.md",
                  lambda: write_results_md(settings, results, similarity, command, last_results), "results.md")
