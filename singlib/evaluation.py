"""The evaluation harness: fixed scenes, episodes on both cores, rates with Wilson intervals.

* **Scenes and episodes** come from ``singlib.rollout`` (``scene_seeds``,
  ``run_episode``). An episode is fully determined by its scene seed and the
  policy, so running them in worker processes gives exactly the numbers of one process.
* **Metrics** (the paper's section V; environment.md, "The heuristics (ES, LES) and the evaluation"):
  success rate = singulated / all episodes, with a Wilson
  95 % interval; the released code's rate (invalid endings left out of the
  denominator); fell rate; mean and standard deviation of the number of pushes
  over successful episodes.
* **Seeds and comparisons**: ``aggregate`` summarises the evaluations of one policy's seeds; ``compare_success``
  and ``compare_methods`` test one training method against another over training seeds (the unit of evidence for
  a method, docs/evidence.md); ``paired_runs`` compares fixed agents scene by scene. The statistics themselves
  live in ``singlib.stats``.
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .agents import make_policy
from .config import REPRODUCTION, SingulationConfig, __version__
from .env import SingulationEnv
from .files import atomic_write_text, digest_path, json_text, plain, read_json
from .processes import cap_workers, worker_pool
from .rollout import DEFAULT_EVALUATION_SEED, run_episode, scene_seeds
from .stats import (
    paired_success_test,
    permutation_test,
    probability_of_improvement,
    smallest_permutation_p,
    standard_error,
    two_level_bootstrap,
    two_level_difference_interval,
    welch_test,
    wilson_interval,
)
from .terminal import Ending



def summarize(records: list[dict]) -> dict:
    """Rates and push statistics of a list of episode records."""
    n = len(records)
    endings = [r["terminal"] for r in records]
    counts = {str(t): endings.count(t) for t in Ending}
    success = counts[Ending.SINGULATED]
    pushes = np.array([r["pushes"] for r in records if r["terminal"] == Ending.SINGULATED], dtype=float)
    valid = n - counts[Ending.INVALID]
    return {
        "episodes": n,
        "success_rate": success / n if n else 0.0,
        "success_ci": list(wilson_interval(success, n)),
        "success_rate_code": success / valid if valid else 0.0,
        "success_ci_code": list(wilson_interval(success, valid)),
        "fell_rate": counts[Ending.FELL] / n if n else 0.0,
        "fell_ci": list(wilson_interval(counts[Ending.FELL], n)),
        "max_steps_rate": counts[Ending.MAX_STEPS] / n if n else 0.0,
        "invalid_rate": counts[Ending.INVALID] / n if n else 0.0,
        "terminal_counts": counts,
        "mean_pushes": float(pushes.mean()) if len(pushes) else math.nan,
        "std_pushes": float(pushes.std(ddof=1)) if len(pushes) > 1 else math.nan,
        "sem_pushes": standard_error(pushes),
    }


def aggregate(runs: list[dict]) -> dict:
    """Seeds of one policy (a list of ``evaluate`` results): the success mean over seeds with its interval over
    seeds (``success_seed_ci``: the two-level bootstrap of ``singlib.stats.two_level_bootstrap``, seeds then scenes,
    within [0, 1]), the pooled Wilson interval over all episodes (``success_ci``: the scenes' noise only, for these
    very agents), the fell rate and the pushes of the successful episodes."""
    rates = seed_rates(runs)
    successes = sum(r["terminal_counts"][Ending.SINGULATED] for r in runs)
    episodes = sum(r["episodes"] for r in runs)
    pushes = [rec["pushes"] for r in runs for rec in r["records"] if rec["terminal"] == Ending.SINGULATED]
    return {"policy": runs[0]["policy"], "seeds": len(runs), "success_rate": float(rates.mean()),
            "success_seed_ci": list(two_level_bootstrap(seed_outcomes(runs))),
            "success_per_seed": rates.tolist(), "success_ci": list(wilson_interval(successes, episodes)),
            "fell_rate": float(np.mean([r["fell_rate"] for r in runs])),
            "mean_pushes": float(np.mean(pushes)) if pushes else math.nan,
            "std_pushes": float(np.std(pushes, ddof=1)) if len(pushes) > 1 else math.nan,
            "episodes": episodes}


def episode_successes(runs: list[dict]) -> np.ndarray:
    """bool (episodes of all runs,): every episode's success, run after run, scene after scene (the pairs of
    ``singlib.stats.paired_success_test`` when two policies' runs were on the same scenes, seed k with seed k)."""
    return np.array([rec["terminal"] == Ending.SINGULATED for r in runs for rec in r["records"]], bool)


def paired_runs(runs_a: list[dict], runs_b: list[dict], name_a: str, name_b: str, hint: str = "") -> dict:
    """Two policies' evaluations compared scene by scene, seed k with seed k: the first k = min(len(runs_a),
    len(runs_b)) runs of each, whose scene seeds must agree run for run and episode for episode.

    Returns ``singlib.stats.paired_success_test``'s dict (difference a - b, only_a, only_b, pairs, McNemar p) with
    ``seeds`` = k. ValueError naming both policies (and ``hint``, what to do) when they met different scenes: a
    paired test of unpaired outcomes would be silently wrong."""
    k = min(len(runs_a), len(runs_b))
    a, b = runs_a[:k], runs_b[:k]
    if [[rec["scene_seed"] for rec in r["records"]] for r in a] != [[rec["scene_seed"] for rec in r["records"]]
                                                                   for r in b]:
        raise ValueError(f"{name_a} and {name_b} were evaluated on different scenes" + (f"; {hint}" if hint else ""))
    return {"seeds": k, **paired_success_test(episode_successes(a), episode_successes(b))}


def seed_rates(runs: list[dict]) -> np.ndarray:
    """float (runs,): each run's (training seed's) success rate, in run order."""
    return np.array([r["success_rate"] for r in runs])


def seed_outcomes(runs: list[dict]) -> list[np.ndarray]:
    """One bool array (scenes,) of successes per run (training seed), in run order."""
    return [np.array([rec["terminal"] == Ending.SINGULATED for rec in r["records"]], bool) for r in runs]


def compare_success(a: dict, b: dict) -> dict:
    """Does method a train more successful agents than method b? Both are ``aggregate`` dicts; the training seeds
    are the samples (docs/evidence.md).

    Returns difference (a - b, success fraction, means over seeds), p_seeds (two-sided Welch t-test on the
    per-seed rates; NaN with fewer than 2 seeds a side), p_permutation (exact, over seeds) with
    p_permutation_floor (the smallest p that many seeds can give), probability_of_improvement (of a over b) and
    seeds_a, seeds_b. ``compare_methods`` adds the two-level bootstrap interval of the difference from the runs.
    """
    rates_a, rates_b = a["success_per_seed"], b["success_per_seed"]
    return {"difference": float(a["success_rate"] - b["success_rate"]), "p_seeds": welch_test(rates_a, rates_b),
            "p_permutation": permutation_test(rates_a, rates_b),
            "p_permutation_floor": smallest_permutation_p(len(rates_a), len(rates_b)),
            "probability_of_improvement": probability_of_improvement(rates_a, rates_b),
            "seeds_a": len(rates_a), "seeds_b": len(rates_b)}


def compare_methods(runs_a: list[dict], runs_b: list[dict]) -> dict:
    """``compare_success`` of two policies' evaluations (one per training seed each) with ``ci``, the 95 % two-level
    bootstrap interval of the difference (``singlib.stats.two_level_difference_interval``: seeds, then scenes), and
    no other bootstrap: the comparison needs only the per-seed rates and that interval."""
    rates_a, rates_b = seed_rates(runs_a), seed_rates(runs_b)
    sides = [{"success_rate": float(r.mean()), "success_per_seed": r.tolist()} for r in (rates_a, rates_b)]
    return {**compare_success(*sides),
            "ci": two_level_difference_interval(seed_outcomes(runs_a), seed_outcomes(runs_b))}


# --- running many episodes ------------------------------------------------------------------
def _worker_run(job: tuple) -> list[tuple[int, dict]]:
    policy_name, model, autoencoder, config_dict, reward, chunk, device = job
    config = SingulationConfig.from_dict(config_dict)
    env = SingulationEnv(config, reward=reward)
    policy = make_policy(policy_name, config, model=model, device=device, autoencoder=autoencoder)
    return [(index, run_episode(env, policy, seed)) for index, seed in chunk]


def evaluation_pool(workers: int):
    """``with evaluation_pool(workers) as pool:`` one worker pool for many ``evaluate(..., pool=pool)`` calls, of at
    most the usable cores (``cap_workers``); None with one worker. Its processes start at the first evaluation that
    uses them; each evaluation would otherwise start its own, a few seconds each."""
    workers = cap_workers(workers)
    return worker_pool(workers) if workers > 1 else contextlib.nullcontext()


def evaluate(policy: str, episodes: int = REPRODUCTION.episodes, seed: int = DEFAULT_EVALUATION_SEED, *,
             scene_set: str = "evaluation", workers: int = REPRODUCTION.workers,
             config: SingulationConfig | None = None, model: str | None = None, autoencoder: str | None = None,
             reward: str = "sparse", progress: bool = True, device: str = "cpu",
             pool=None, keep_progress=None) -> dict:
    """Evaluate a named policy on ``episodes`` scenes of a scene set; returns the results dict.

    workers: processes (1 runs in this process), at most the usable cores (``cap_workers``, with a note). The
    results do not depend on it. autoencoder: a learned policy's autoencoder file (default: the one its actor
    file records, else the shipped one).
    device: where a learned policy's autoencoder and actor run ('cpu', 'cuda', 'auto'; ``singlib.device``).
    pool: an open ``evaluation_pool`` to run the episodes on instead of starting ``workers`` new processes (then
    ``workers`` is the pool's): a study of many evaluations keeps one pool for all of them and saves each one the
    start of its workers (a few seconds).
    keep_progress: a file where the finished episodes are kept as they come in (atomically, with a digest): an
    evaluation stopped mid-way (a worker killed, Ctrl-C) and started again with the same arguments plays only the
    episodes that file lacks, and gives the records an uninterrupted run gives; the file is removed at the end.
    The dict holds policy, episodes, seed, scene_set, the summary of ``summarize``,
    the config, and ``records`` (one per episode, in scene order).
    """
    config = config or SingulationConfig()
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    workers = pool.workers if pool is not None else cap_workers(workers)
    # fail here, clearly, before any worker starts
    make_policy(policy, config, model=model, device=device, autoencoder=autoencoder)
    seeds = scene_seeds(scene_set, episodes, seed)
    start = time.perf_counter()
    identity = plain({"policy": policy, "model": model, "autoencoder": autoencoder, "reward": reward,
                      "seeds": seeds, "config": config.to_dict()})
    records = _kept_records(keep_progress, identity, episodes)
    indexed = [(i, s) for i, s in enumerate(seeds) if records[i] is None]
    bar = tqdm(total=episodes, initial=episodes - len(indexed), desc=f"evaluate {policy}", disable=not progress)
    # Small interleaved chunks keep both cores busy to the end, the bar moving and the kept progress fresh; one
    # process keeping no progress plays them all in one job (one policy built).
    size = max(1, min(10, len(indexed) // (4 * workers))) if indexed else 1
    if workers == 1 and pool is None and keep_progress is None:
        size = max(1, len(indexed))
    jobs = [(policy, model, autoencoder, config.to_dict(), reward, indexed[i:i + size], device)
            for i in range(0, len(indexed), size)]
    if workers == 1 and pool is None:
        finished = map(_worker_run, jobs)
        runner_context = contextlib.nullcontext()
    else:
        runner_context = contextlib.nullcontext(pool) if pool is not None else worker_pool(workers)
    with bar, runner_context as runner:                 # the bar ends its line whatever happens (an error's own)
        if runner is not None:
            finished = runner.map(_worker_run, jobs)
        for done in finished:
            for index, record in done:
                records[index] = record
            bar.update(len(done))
            if keep_progress is not None:
                atomic_write_text(keep_progress, json_text({"identity": identity, "records": records}), digest=True)
    if keep_progress is not None:
        for leftover in (Path(keep_progress), digest_path(keep_progress)):
            leftover.unlink(missing_ok=True)
    return {
        "policy": policy,
        "model": model,
        "episodes": episodes,
        "seed": seed,
        "scene_set": scene_set,
        **summarize(records),
        "seconds": time.perf_counter() - start,
        "workers": workers,
        "singlib_version": __version__,
        "config": config.to_dict(),
        "records": records,
    }


def progress_file(out) -> Path:
    """Where an evaluation written to ``out`` keeps its finished episodes while it runs (``keep_progress``):
    ``.<name>.progress`` beside it."""
    out = Path(out)
    return out.with_name(f".{out.name}.progress")


def _kept_records(path, identity: dict, episodes: int) -> list:
    """The records a stopped evaluation of the same ``identity`` kept in ``path`` (None for the episodes it had not
    played), or all None: no file, another evaluation's, or one that does not verify (it is then played anew)."""
    if path is None or not Path(path).exists():
        return [None] * episodes
    try:
        kept = read_json(path, "evaluation progress")
    except ValueError as error:
        print(f"[evaluate] {error}: playing every episode again", flush=True)
        return [None] * episodes
    if kept.get("identity") != identity or len(kept.get("records", ())) != episodes:
        return [None] * episodes
    return list(kept["records"])


def format_summary(results: dict) -> str:
    """One screen of text: success with its interval, the code's rate, fell rate, pushes, time."""
    lo, hi = results["success_ci"]
    counts = results["terminal_counts"]
    return "\n".join([
        f"policy {results['policy']} on {results['episodes']} {results['scene_set']} scenes (seed {results['seed']})",
        f"  success        {100 * results['success_rate']:5.1f} %   95 % CI [{100 * lo:.1f}, {100 * hi:.1f}]",
        f"  (code's rate)  {100 * results['success_rate_code']:5.1f} %   invalid endings left out",
        f"  fell           {100 * results['fell_rate']:5.1f} %   max steps {100 * results['max_steps_rate']:.1f} %"
        f"   invalid {counts['invalid']}",
        f"  pushes         {results['mean_pushes']:.2f} +- {results['std_pushes']:.2f} (mean +- std, successes)",
        f"  endings        {counts}",
        f"  time           {results['seconds']:.1f} s with {results['workers']} worker(s)",
    ])


def results_table(results_list: list[dict]) -> str:
    """A Markdown table of several evaluations: success with its CI, the code's rate, fell, pushes."""
    rows = ["| policy | episodes | success % | 95 % CI | code's rate % | fell % | pushes (mean +- std) |",
            "|---|---|---|---|---|---|---|"]
    for r in results_list:
        lo, hi = r["success_ci"]
        rows.append(f"| {r['policy']} | {r['episodes']} | {100 * r['success_rate']:.1f} | "
                    f"[{100 * lo:.1f}, {100 * hi:.1f}] | {100 * r['success_rate_code']:.1f} | "
                    f"{100 * r['fell_rate']:.1f} | {r['mean_pushes']:.2f} +- {r['std_pushes']:.2f} |")
    return "\n".join(rows)


REGENERATE_RESULTS = "run `singlib evaluate` again to make it"


def save_results(results: dict, path: str | Path) -> Path:
    """Write results as JSON atomically (a temporary file, then a rename), with its digest beside it."""
    return atomic_write_text(path, json_text(results, indent=1), digest=True)


def load_results(path: str | Path) -> dict:
    """Read results written by ``save_results``, checked against their digest; one clear line for a missing,
    corrupt or foreign file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no evaluation results at {path}")
    results = read_json(path, "evaluation results", REGENERATE_RESULTS)
    missing = {"policy", "episodes", "success_rate", "records"} - set(results)
    if missing:
        raise ValueError(f"{path} is missing {sorted(missing)}: not singlib evaluation results")
    return results


def first_scenes(results: dict, n: int) -> dict:
    """The results of ``evaluate`` (or ``evaluate_policy``) restricted to their first ``n`` scenes, summary
    recomputed: to compare a shorter evaluation with a longer one on exactly the same scenes."""
    if not 1 <= n <= results["episodes"]:
        raise ValueError(f"n must be in [1, {results['episodes']}] (the scenes these results hold), got {n}")
    records = results["records"][:n]
    return {**results, **summarize(records), "episodes": n, "records": records}


# --- a policy of your own (notebook 13) ------------------------------------------------------------------------
OBSERVED_INFO_KEYS = frozenset({"visual_state", "heightmap", "target_mask", "edge_distances", "pushes", "push",
                                "terminal"})
"""What a policy may read from the env's info without declaring more: what the robot's camera and its own last
push tell it. Everything else (``full_state``, ``boxes``, ``scene``, ``obstacles``, ...) is the simulator's exact
state, privileged: a policy that reads it sets ``uses_full_state = True`` and its results say so."""


class ObservedInfo(dict):
    """The env's info with the privileged entries taken out; asking for one raises a KeyError that says why."""

    def __init__(self, info: dict):
        super().__init__({k: v for k, v in info.items() if k in OBSERVED_INFO_KEYS})
        self.withheld = sorted(set(info) - OBSERVED_INFO_KEYS)

    def _refuse(self, key):
        raise KeyError(f"info[{key!r}] is the simulator's exact state, withheld from a policy that does not "
                       f"declare uses_full_state = True (it may read {sorted(OBSERVED_INFO_KEYS)})")

    def __missing__(self, key):
        self._refuse(key)

    def get(self, key, default=None):
        if key in self.withheld:
            self._refuse(key)
        return super().get(key, default)


def uses_full_state(policy) -> bool:
    """Whether ``policy`` declares that it reads the privileged state (attribute ``uses_full_state``)."""
    return bool(getattr(policy, "uses_full_state", False))


class _Honest:
    """A policy seen through ``ObservedInfo`` unless it declares ``uses_full_state``; counts its calls."""

    def __init__(self, policy):
        self.policy, self.name, self.calls = policy, getattr(policy, "name", type(policy).__name__), 0
        self.privileged = uses_full_state(policy)

    def reset(self, seed=None):
        self.policy.reset(seed)

    def act(self, visual_state, info):
        self.calls += 1
        return self.policy.act(visual_state, info if self.privileged else ObservedInfo(info))


def evaluate_policy(policy, episodes: int = REPRODUCTION.episodes, seed: int = DEFAULT_EVALUATION_SEED, *,
                    scene_set: str = "evaluation", config: SingulationConfig | None = None,
                    progress: bool = True) -> dict:
    """Evaluate a policy *object* (anything with ``reset(seed)``, ``act(visual_state, info)`` and a ``name``) on the
    same scenes as ``evaluate``: the first ``episodes`` scenes of the scene set, in this process.

    Unless the policy declares ``uses_full_state = True`` it gets the info as ``ObservedInfo`` (the privileged
    entries withheld). Returns the dict of ``evaluate`` (records in scene order, the summary, seconds) with
    ``uses_full_state`` added; the records carry no ES / LES actions.
    """
    config = config or SingulationConfig()
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    honest = _Honest(policy)
    env = SingulationEnv(config)
    seeds = scene_seeds(scene_set, episodes, seed)
    start = time.perf_counter()
    records = [run_episode(env, honest, s, record_heuristics=False)
               for s in tqdm(seeds, desc=f"evaluate {honest.name}", unit="scene", disable=not progress)]
    return {
        "policy": honest.name,
        "model": None,
        "episodes": episodes,
        "seed": seed,
        "scene_set": scene_set,
        **summarize(records),
        "seconds": time.perf_counter() - start,
        "workers": 1,
        "uses_full_state": honest.privileged,
        "singlib_version": __version__,
        "config": config.to_dict(),
        "records": records,
    }


def check_policy(policy, results: dict | None = None, scenes: int = 3,
                 config: SingulationConfig | None = None) -> list[str]:
    """Check a policy of your own for its interface and for honest mistakes (not for how well it singulates).

    What it checks, playing the first ``scenes`` validation scenes (never evaluation scenes) twice each: that the
    policy has ``name``, ``reset`` and ``act``; that ``act`` returns two finite numbers in [-1, 1]; that the same
    scene gives the same actions twice (after ``reset(seed)``); that it reads no privileged entry of ``info``
    (``full_state``, ``boxes``, ...) unless it declares ``uses_full_state = True``; and, given its ``results``
    (``evaluate_policy``'s dict), that their records are of the evaluation scenes in order, under the policy's
    name and with the declaration it has now.

    What it does not check: it is no sandbox, and it cannot tell an honest policy from one written to cheat. The
    policy runs in this process, beside the env, so nothing stops one that reaches the env or its simulator
    another way (``sys._getframe``, ``gc``), rebuilds the scene from the seed ``reset`` hands it, or behaves
    well only on the validation scenes it is checked on. ``results`` are taken as given: their numbers (success
    rate, interval, pushes, endings) are not recomputed from the records, so edited results pass. To grade a
    policy you cannot trust, use the instructor's mode, ``singlib grade-policy FILE.py`` (``singlib.grading``):
    the policy in its own process that receives only observations, on scenes it has never seen, success computed
    from the grader's own episodes.

    Returns the problems found, one line each ([] when it passes).
    """
    config = config or SingulationConfig()
    problems = []
    if not isinstance(getattr(policy, "name", None), str) or not policy.name:
        problems.append("the policy needs a name: a class attribute name = '...' (it labels the results)")
    for method in ("reset", "act"):
        if not callable(getattr(policy, method, None)):
            problems.append(f"the policy has no {method}() method (see singlib.policies.Policy)")
    if problems:
        return problems
    env, honest = SingulationEnv(config), _Honest(policy)
    for scene in scene_seeds("validation", scenes, seed=DEFAULT_EVALUATION_SEED):
        played = []
        for _ in range(2):
            try:
                record = run_episode(env, _Checked(honest), scene, record_heuristics=False)
            except KeyError as error:
                if "withheld" in str(error):
                    return [*problems, f"it reads the privileged state without declaring it: {error.args[0]}"]
                raise
            except _BadAction as error:
                return [*problems, str(error)]
            played.append(record["actions"])
        if played[0] != played[1]:
            problems.append(f"validation scene {scene}: two runs after reset({scene}) pushed differently; "
                            "a random policy must draw from a generator seeded in reset(seed)")
    if results is not None:
        n = results.get("episodes", 0)
        seeds = [r["scene_seed"] for r in results.get("records", [])]
        expected = scene_seeds("evaluation", n, results.get("seed", DEFAULT_EVALUATION_SEED))
        if results.get("scene_set") != "evaluation" or seeds != expected:
            problems.append("the results are not from the evaluation scenes in order: use evaluate_policy")
        if results.get("policy") != policy.name:
            problems.append(f"the results are of {results.get('policy')!r}, not of {policy.name!r}")
        if bool(results.get("uses_full_state")) != uses_full_state(policy):
            problems.append("the results were made with another uses_full_state declaration than the policy's")
    return problems


class _BadAction(Exception):
    pass


class _Checked:
    """A policy whose every action is checked: shape (2,), finite, in [-1, 1]."""

    def __init__(self, policy):
        self.policy = policy

    def reset(self, seed=None):
        self.policy.reset(seed)

    def act(self, visual_state, info):
        action = np.asarray(self.policy.act(visual_state, info), dtype=float)
        if action.shape != (2,):
            raise _BadAction(f"act() must return two numbers (a0, a1), it returned shape {action.shape}")
        if not np.all(np.isfinite(action)) or np.any(np.abs(action) > 1):
            raise _BadAction(f"act() must return numbers in [-1, 1], it returned {action.tolist()}")
        return action.astype(np.float32)
