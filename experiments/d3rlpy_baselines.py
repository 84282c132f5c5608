"""d3rlpy's offline algorithms (TD3+BC, IQL, CQL, and BC on the heuristics' actions) on singlib's dataset.

The same transitions and actor inputs as singlib's DDPG (``singlib.actor_input.training_arrays``: the run's
autoencoder, its standardised latent + the 4 edge distances, 260 numbers), the paper's batch, discount and
networks, and the same number of gradient steps; every epoch's policy is saved and scored on the validation scenes
singlib's trainer uses; the best epoch (earliest on ties) and the last one are evaluated on the 200 evaluation
scenes with singlib's harness (``singlib.rollout.run_episode`` + ``singlib.evaluation.summarize``).

    bash experiments/d3rlpy_setup.sh                      # its own venv: d3rlpy pins gymnasium 1.0.0
    .venv-d3rlpy/bin/python experiments/d3rlpy_baselines.py --run runs/paper --out results/d3rlpy
    .venv-d3rlpy/bin/python experiments/d3rlpy_baselines.py --run runs/paper --out results/d3rlpy --bench-only

What the critics see: d3rlpy's algorithms give the actor and the critic one observation, so here both see the
actor's input (latent + edges). singlib's DDPG is asymmetric: its critic sees the privileged full state (144
numbers), which the actor never does. Feeding d3rlpy the full state would hand it to the actor too, and a policy that
reads the exact poses is not one a camera can run, so d3rlpy's critics do without it; the comparison with singlib's
own symmetric ablation (``singlib train --critic-input actor``) is the like-for-like one.

What is kept from each algorithm: its own learning rates, target-update rate and regularisers, the defaults its
authors tuned (``d3rlpy.algos.*Config``); what is the paper's: batch 32, discount 0.9, hidden layers 3 x 512 for
every actor, critic and value network, 50 passes over the N transitions (ceil(N / 32) steps each). BC learns the
ES or LES action (the heuristic's full push, direction and distance, recomputed on every state a push starts from)
with the same schedule.

Resumable: each run (algorithm, target, seed) is a folder; after every epoch it holds that epoch's policy
(TorchScript, ``policy_epoch<k>.pt``), the networks and optimiser states to go on (``model_last.d3``) and
``progress.json``; a second call goes on after the last finished epoch (d3rlpy's sampler is reseeded per epoch and
its step counter set to the steps done, so a resumed run makes the same updates as an uninterrupted one). Results:
``<run>/result.json``, ``summary.json`` and ``summary.md`` (mean and spread over seeds), ``bench.json``, each
with its SHA-256 sidecar while the runs are written; at the end the folder is sealed (``singlib.files.seal``: one
``SHA256SUMS`` a folder in place of the sidecars).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from singlib.actor_input import ActorInput, actor_inputs_per_state, heuristic_actions
from singlib.agents import BEYOND_POLICIES, LEARNED_POLICIES, POLICY_LABELS
from singlib.config import DEFAULT_SIZES, REPRODUCTION, DDPGConfig, Range, ReproductionConfig
from singlib.dataset import load_dataset
from singlib.ddpg import Batch, DDPGAgent, make_optimizers, update
from singlib.env import SingulationEnv
from singlib.evaluation import aggregate, compare_methods, paired_runs, summarize
from singlib.files import (atomic_write_json, atomic_write_text, file_digest, read_json, seal,
                           verify_digest, write_digest)
from singlib.observation import codes_from_visual_state
from singlib.policies import Policy
from singlib.reproduce import load_evaluations
from singlib.rollout import run_episode, scene_seeds
from singlib.stats import p_value_text
from singlib.terminal import Ending

ALGORITHMS = ("td3+bc", "iql", "cql", "bc")
REWARD_TARGETS = ("sparse", "es", "les")
"""What TD3+BC, IQL and CQL learn from: a reward scheme of singlib.rewards."""
IMITATION_TARGETS = ("es", "les")
"""What BC learns from: the actions of a heuristic."""
PAPER = DDPGConfig()


# --- the data: the same transitions and actor inputs as singlib's DDPG ---------------------------------------------

def load_inputs(dataset_dir: Path, autoencoder: Path):
    """The dataset and the actor's input of every state (cached beside the dataset, as singlib's trainer does)."""
    dataset = load_dataset(dataset_dir)
    per_state = actor_inputs_per_state(dataset, ActorInput(autoencoder), cache_dir=dataset_dir)
    return dataset, per_state


def episode_rows(dataset, per_state: np.ndarray, scheme: str) -> dict:
    """d3rlpy's MDPDataset rows for one reward scheme: the N transitions, episode by episode.

    d3rlpy reads an episode as consecutive rows and takes a transition's next observation from the next row. So an
    episode that ends terminated is its T rows (the last one terminal); one that does not (time limit, or the
    episode the dataset's N cuts) gets one more row, its final state, flagged as a timeout, whose action and
    reward d3rlpy never uses: T transitions either way, each with singlib's next state.
    Returns observations (R, L + 4), actions (R, 2), rewards (R,), terminals (R,), timeouts (R,) and
    is_transition (R,) (False on the added rows).
    """
    rewards, done = dataset.rewards(scheme), dataset.done()
    starts = np.flatnonzero(np.r_[True, dataset.episode[1:] != dataset.episode[:-1]])
    ends = np.r_[starts[1:], len(dataset)]
    rows = {name: [] for name in ("observations", "actions", "rewards", "terminals", "timeouts", "is_transition")}
    for start, end in zip(starts, ends, strict=True):
        moves = slice(start, end)
        terminated = bool(done[end - 1])
        t = end - start
        rows["observations"].append(per_state[dataset.state[moves]])
        rows["actions"].append(dataset.action[moves])
        rows["rewards"].append(rewards[moves])
        rows["terminals"].append(np.r_[np.zeros(t - 1), float(terminated)])
        rows["timeouts"].append(np.zeros(t))
        rows["is_transition"].append(np.ones(t, bool))
        if not terminated:
            rows["observations"].append(per_state[dataset.next_state[end - 1]][None])
            rows["actions"].append(np.zeros((1, dataset.action.shape[1]), np.float32))
            rows["rewards"].append(np.zeros(1, np.float32))
            rows["terminals"].append(np.zeros(1))
            rows["timeouts"].append(np.ones(1))
            rows["is_transition"].append(np.zeros(1, bool))
    joined = {name: np.concatenate(parts) for name, parts in rows.items()}
    joined["observations"] = joined["observations"].astype(np.float32)
    joined["actions"] = joined["actions"].astype(np.float32)
    joined["rewards"] = joined["rewards"].astype(np.float32)
    return joined


def check_same_transitions(buffer, dataset, per_state: np.ndarray, scheme: str) -> None:
    """Raise unless d3rlpy's transitions are singlib's, in order: observation, action, reward, done, and the next
    observation wherever the transition does not terminate (d3rlpy puts zeros there; singlib's target ignores it)."""
    from d3rlpy.dataset import BasicTransitionPicker  # only in the d3rlpy venv

    pick = BasicTransitionPicker()
    picked = [pick(episode, i) for episode in buffer.episodes for i in range(episode.transition_count)]
    if len(picked) != len(dataset):
        raise AssertionError(f"d3rlpy sees {len(picked)} transitions, singlib's dataset has {len(dataset)}")
    done = dataset.done()
    checks = {"observation": (np.stack([t.observation for t in picked]), per_state[dataset.state]),
              "action": (np.stack([t.action for t in picked]), dataset.action),
              "reward": (np.array([t.reward[0] for t in picked]), dataset.rewards(scheme)),
              "done": (np.array([float(t.terminal) for t in picked]) > 0, done),
              "next observation": (np.stack([t.next_observation for t in picked])[~done],
                                   per_state[dataset.next_state][~done])}
    for name, (theirs, ours) in checks.items():
        if not np.array_equal(theirs, ours):
            raise AssertionError(f"d3rlpy's {name}s differ from singlib's ({scheme} reward)")


def heuristic_labels(dataset, policy: str, cache_dir: Path, progress: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(states, actions): the state each push of the dataset starts from, int (N,), and the ES or LES action
    there, float32 (N, 2).

    The dataset stores only the heuristics' directions; the full actions (direction and distance) are singlib's
    ``actor_input.heuristic_actions``, the labels of singlib's own behaviour cloning (one-line error where a state
    has none), cached beside the dataset (``cache_dir``) with its digest.
    """
    return dataset.state, heuristic_actions(dataset, policy, cache_dir=cache_dir, progress=progress)


def make_buffer(rows: dict):
    import d3rlpy  # only in the d3rlpy venv

    return d3rlpy.dataset.MDPDataset(observations=rows["observations"], actions=rows["actions"],
                                     rewards=rows["rewards"], terminals=rows["terminals"], timeouts=rows["timeouts"],
                                     action_space=d3rlpy.ActionSpace.CONTINUOUS)


def imitation_buffer(per_state: np.ndarray, states: np.ndarray, actions: np.ndarray):
    """BC's data: each (state, heuristic action) a one-step episode (BC reads observations and actions only)."""
    n = len(states)
    return make_buffer({"observations": per_state[states].astype(np.float32), "actions": actions,
                        "rewards": np.zeros(n, np.float32), "terminals": np.ones(n), "timeouts": np.zeros(n)})


# --- the algorithms ------------------------------------------------------------------------------------------------

def make_algorithm(name: str, batch_size: int = PAPER.batch_size, gamma: float = PAPER.gamma,
                   hidden: tuple = PAPER.hidden):
    """A d3rlpy algorithm with the paper's batch, discount and networks, each algorithm's own rates otherwise."""
    import d3rlpy  # only in the d3rlpy venv

    encoder = d3rlpy.models.VectorEncoderFactory(hidden_units=list(hidden))
    if name == "td3+bc":
        config = d3rlpy.algos.TD3PlusBCConfig(batch_size=batch_size, gamma=gamma, actor_encoder_factory=encoder,
                                              critic_encoder_factory=encoder)
    elif name == "iql":
        config = d3rlpy.algos.IQLConfig(batch_size=batch_size, gamma=gamma, actor_encoder_factory=encoder,
                                        critic_encoder_factory=encoder, value_encoder_factory=encoder)
    elif name == "cql":
        config = d3rlpy.algos.CQLConfig(batch_size=batch_size, gamma=gamma, actor_encoder_factory=encoder,
                                        critic_encoder_factory=encoder)
    elif name == "bc":
        config = d3rlpy.algos.BCConfig(batch_size=batch_size, encoder_factory=encoder)
    else:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {name!r}")
    return config.create(device="cpu")


class D3rlpyPolicy(Policy):
    """A saved d3rlpy policy (TorchScript, ``save_policy``) behind singlib's actor input, as a singlib policy."""

    def __init__(self, policy_file, actor_input: ActorInput, name: str):
        self.module = torch.jit.load(str(policy_file), map_location="cpu")
        self.module.eval()
        self.actor_input = actor_input
        self.name = name

    def act(self, visual_state, info):
        obs = self.actor_input(codes_from_visual_state(visual_state)[None], np.asarray(info["edge_distances"])[None])
        with torch.no_grad():
            action = self.module(torch.from_numpy(obs))[0].numpy()
        return np.clip(action, -1.0, 1.0).astype(np.float32)     # Gaussian policies' means can overshoot by ~1e-7


def success_rate(policy: Policy, seeds: list[int], env: SingulationEnv,
                 record_heuristics: bool = True) -> tuple[float, list[dict]]:
    """The fraction of the scenes ``seeds`` the policy singulates, and the episodes' records (``run_episode``'s;
    with the ES and LES actions on every state unless ``record_heuristics`` is False, as in validation)."""
    records = [run_episode(env, policy, s, record_heuristics) for s in seeds]
    return sum(r["terminal"] == Ending.SINGULATED for r in records) / len(records), records


# --- one run: train epoch by epoch, resumable; validate; evaluate best and last ----------------------------------

def _atomic_model_save(path: Path, save) -> None:
    """``save(file name)`` (d3rlpy writes in place) into a temporary name, renamed, then its digest."""
    temporary = path.with_name(f"partial.{path.name}")         # d3rlpy picks the format by the extension
    save(str(temporary))
    os.replace(temporary, path)
    write_digest(path)


def run_one(algorithm_name: str, target: str, seed: int, buffer, steps_per_epoch: int, args, actor_input,
            autoencoder: Path, dataset_digest: str) -> dict:
    """Train (or go on training) one run and evaluate it; returns its result (also written to result.json)."""
    import d3rlpy  # only in the d3rlpy venv
    from d3rlpy.logging import NoopAdapterFactory  # only in the d3rlpy venv

    folder = Path(args.out) / f"{algorithm_name}_{target}_seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    settings = {"algorithm": algorithm_name, "target": target, "seed": seed, "epochs": args.epochs,
                "batch_size": args.batch_size, "steps_per_epoch": steps_per_epoch, "dataset_digest": dataset_digest,
                "autoencoder_digest": file_digest(autoencoder), "validation_scenes": args.validation_scenes,
                "d3rlpy": d3rlpy.__version__, "torch": torch.__version__}
    result_path = folder / "result.json"
    if result_path.exists():
        done = read_json(result_path, "d3rlpy run result", "delete it: the run is evaluated again")
        if done["settings"] == settings and done["evaluation"]["last"]["episodes"] == args.episodes:
            return done                              # (another --episodes: evaluated again, not trained again)
    progress_path = folder / "progress.json"
    progress = {"settings": settings, "epochs_done": 0, "validation": [], "seconds_training": 0.0,
                "seconds_validation": 0.0}
    if progress_path.exists():
        progress = read_json(progress_path, "d3rlpy run progress", "delete the run's folder: it trains again")
        if progress["settings"] != settings:
            raise ValueError(f"{folder} was trained with other settings ({progress['settings']}); use another --out")
    algorithm = make_algorithm(algorithm_name, args.batch_size)
    d3rlpy.seed(seed)
    algorithm.build_with_dataset(buffer)
    model_path = folder / "model_last.d3"
    if progress["epochs_done"]:
        verify_digest(model_path, "d3rlpy model", "delete the run's folder: it trains again")
        algorithm.load_model(str(model_path))
        # d3rlpy's step counter is not in the model file, and TD3+BC updates its actor and targets on every
        # 2nd step of it: without this, a resumed run would update them on other steps than an uninterrupted one
        algorithm.set_grad_step(progress["epochs_done"] * steps_per_epoch)
    env = SingulationEnv()
    validation_seeds = scene_seeds("validation", args.validation_scenes, REPRODUCTION.evaluation_seed)
    name = f"{algorithm_name}-{target}"
    for epoch in range(progress["epochs_done"] + 1, args.epochs + 1):
        d3rlpy.seed(seed * 100_003 + epoch)           # this epoch's batches: the same whether resumed or not
        start = time.perf_counter()
        algorithm.fit(buffer, n_steps=steps_per_epoch, n_steps_per_epoch=steps_per_epoch, show_progress=False,
                      logger_adapter=NoopAdapterFactory(), experiment_name=name, with_timestamp=False)
        progress["seconds_training"] += time.perf_counter() - start
        _atomic_model_save(folder / f"policy_epoch{epoch:03d}.pt", algorithm.save_policy)
        start = time.perf_counter()
        score = (success_rate(D3rlpyPolicy(folder / f"policy_epoch{epoch:03d}.pt", actor_input, name),
                              validation_seeds, env, record_heuristics=False)[0] if validation_seeds else math.nan)
        progress["seconds_validation"] += time.perf_counter() - start
        _atomic_model_save(model_path, algorithm.save_model)
        progress["validation"].append(score)
        progress["epochs_done"] = epoch
        atomic_write_json(progress_path, progress, digest=True)
        print(f"[d3rlpy] {name} seed {seed} epoch {epoch}/{args.epochs}: validation {score:.3f}", flush=True)
    scores = np.array(progress["validation"], float)
    best_epoch = int(np.nanargmax(scores)) + 1 if np.isfinite(scores).any() else args.epochs   # earliest on ties
    evaluation_seeds = scene_seeds("evaluation", args.episodes, REPRODUCTION.evaluation_seed)
    evaluated = {}
    for which, epoch in (("best", best_epoch), ("last", args.epochs)):
        policy = D3rlpyPolicy(folder / f"policy_epoch{epoch:03d}.pt", actor_input, name)
        _, records = success_rate(policy, evaluation_seeds, env)
        evaluated[which] = {"epoch": epoch, **summarize(records), "records": records}
    result = {**progress, "best_epoch": best_epoch, "evaluation": evaluated,
              "policy_digests": {w: file_digest(folder / f"policy_epoch{e['epoch']:03d}.pt")
                                 for w, e in evaluated.items()}}
    atomic_write_json(result_path, result, digest=True)
    return result


# --- the per-step cost beside singlib's DDPG ----------------------------------------------------------------------

def bench(buffers: dict, steps: int, batch_size: int, actor_dim: int, repeats: int = 3) -> dict:
    """Seconds per gradient step (best of ``repeats``) of each d3rlpy algorithm and of singlib's DDPG, one thread,
    with the same actor-input width ``actor_dim`` (L + 4; singlib's critic sees the 144-number full state).

    d3rlpy's figure includes its Python-level sampling of the batch (32 transitions picked one by one), timed on
    its own too; singlib's includes drawing a random batch of rows from its tensors.
    """
    import d3rlpy  # only in the d3rlpy venv

    torch.set_num_threads(1)
    figures = {}

    def best_of(step) -> float:
        step()                                             # warm-up: lazy allocations, first kernels
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(steps):
                step()
            times.append((time.perf_counter() - start) / steps)
        return min(times)

    # singlib's DDPG, the paper's networks, on synthetic rows of the same widths
    config = DDPGConfig(batch_size=batch_size)
    sizes = DEFAULT_SIZES._replace(actor_dim=actor_dim)
    agent = DDPGAgent(config, sizes)
    actor_opt, critic_opt = make_optimizers(agent)
    rng = np.random.default_rng(0)
    n = 4096
    table = Batch(*(torch.as_tensor(x, dtype=torch.float32) for x in (
        rng.normal(size=(n, sizes.actor_dim)), rng.normal(size=(n, sizes.full_state_dim)),
        rng.uniform(-1, 1, (n, 2)), rng.normal(size=n), (rng.random(n) < 0.2),
        rng.normal(size=(n, sizes.actor_dim)), rng.normal(size=(n, sizes.full_state_dim)))))

    def ddpg_step():
        rows = torch.from_numpy(rng.integers(0, n, batch_size))
        update(agent, actor_opt, critic_opt, Batch(*(t.index_select(0, rows) for t in table if t is not None)))

    figures["singlib-ddpg"] = best_of(ddpg_step)
    for name, buffer in buffers.items():
        algorithm = make_algorithm(name, batch_size)
        d3rlpy.seed(0)
        algorithm.build_with_dataset(buffer)
        figures[name] = best_of(lambda a=algorithm, b=buffer: a.update(b.sample_transition_batch(batch_size)))
        figures[f"{name} (sampling only)"] = best_of(lambda b=buffer: b.sample_transition_batch(batch_size))
    reference = figures["singlib-ddpg"]
    return {"seconds_per_step": figures, "ratio_to_singlib_ddpg": {k: v / reference for k, v in figures.items()},
            "batch_size": batch_size, "actor_dim": actor_dim, "steps": steps, "repeats": repeats,
            "threads": torch.get_num_threads(),
            "d3rlpy": d3rlpy.__version__, "torch": torch.__version__}


# --- the summary ---------------------------------------------------------------------------------------------------

def summarize_runs(results: list[dict]) -> dict:
    """Mean and spread over seeds of each (algorithm, target): success on the evaluation scenes, best and last."""
    groups = {}
    for r in results:
        key = f"{r['settings']['algorithm']}/{r['settings']['target']}"
        groups.setdefault(key, []).append(r)
    table = {}
    for key, runs in sorted(groups.items()):
        row = {"seeds": [r["settings"]["seed"] for r in runs]}
        for which in ("best", "last"):
            rates = np.array([r["evaluation"][which]["success_rate"] for r in runs])
            row[which] = {"success_rates": rates.tolist(), "mean": float(rates.mean()),
                          "std": float(rates.std(ddof=1)) if len(rates) > 1 else math.nan,
                          "epochs": [r["evaluation"][which]["epoch"] for r in runs]}
        row["hours_training"] = sum(r["seconds_training"] for r in runs) / 3600
        row["hours_validation"] = sum(r["seconds_validation"] for r in runs) / 3600
        table[key] = row
    return table


def summary_markdown(table: dict, episodes: int) -> str:
    lines = ["# d3rlpy's offline-RL algorithms on singlib's dataset", "",
             f"Success on {episodes} evaluation scenes, %: the mean over seeds, then each seed's rate (d3rlpy; "
             "experiments/d3rlpy_baselines.py)", "",
             "| algorithm / target | seeds | best of validation | last epoch | training h | validation h |",
             "|---|---|---|---|---|---|"]
    def cell(row, which):
        seeds = ", ".join(f"{100 * rate:.1f}" for rate in row[which]["success_rates"])
        return f"{100 * row[which]['mean']:.1f} ({seeds})"

    for key, row in table.items():
        lines.append(f"| {key} | {len(row['seeds'])} | {cell(row, 'best')} | {cell(row, 'last')} | "
                     f"{row['hours_training']:.2f} | {row['hours_validation']:.2f} |")
    return "\n".join(lines) + "\n"


# --- beside singlib's own agents ------------------------------------------------------------------------------------

COUNTERPARTS = {"bc/es": "bc-es", "bc/les": "bc-les"}
"""d3rlpy's BC beside singlib's BC of the same heuristic (``singlib reproduce --beyond``): one objective, two
implementations. Every d3rlpy run is also set beside singlib's RL (DDPG on the sparse reward)."""


def singlib_agents(run: Path, beyond: Path | None = None) -> dict:
    """singlib's trained agents of a ``singlib reproduce`` run: {"best"|"last": {policy: [evaluation per seed]}},
    RL, RL-ES and RL-LES from RUN/evaluations and, where the run has them, the --beyond agents from
    ``beyond`` (default RUN/beyond; results/beyond for the committed records), each file checked against its
    digest."""
    agents = {}
    beyond = (Path(beyond) if beyond is not None else run / "beyond") / "evaluations"
    for which in ("best", "last"):
        agents[which] = load_evaluations(run / "evaluations", which, LEARNED_POLICIES)
        if beyond.is_dir():
            agents[which].update(load_evaluations(beyond, which, BEYOND_POLICIES))
    return agents


def beside_singlib(results: list[dict], agents: dict) -> dict:
    """d3rlpy's runs beside singlib's agents on the same evaluation scenes, best and last: every policy's
    ``aggregate`` (success with the pooled Wilson interval and per-seed rates) and, for each d3rlpy method against
    singlib's RL and (for BC) singlib's BC of the same heuristic, the comparison over every training seed of each
    (``singlib.evaluation.compare_methods``) with McNemar's test on the (scene, seed) pairs, seed k with seed k for
    the first k of each, as detail about these very agents (``scene_pairs``). ValueError when the two were evaluated
    on different scenes."""
    groups = {}
    for r in results:
        groups.setdefault(f"{r['settings']['algorithm']}/{r['settings']['target']}", []).append(r)
    out = {}
    for which in ("best", "last"):
        ours = agents[which]
        theirs = {key: [{**r["evaluation"][which], "policy": f"d3rlpy {key}"} for r in runs]
                  for key, runs in sorted(groups.items())}
        paired = []
        for key, evaluations in theirs.items():
            for reference in ("rl", COUNTERPARTS.get(key)):
                if reference not in ours:
                    continue
                pairs = paired_runs(evaluations, ours[reference], f"d3rlpy {key}", f"singlib's {reference}",
                                    hint="give --episodes the run's number of evaluation scenes")
                paired.append({"d3rlpy": key, "singlib": reference, **compare_methods(evaluations, ours[reference]),
                               "scene_pairs": pairs})
        out[which] = {"d3rlpy": {key: aggregate(e) for key, e in theirs.items()},
                      "singlib": {policy: aggregate(e) for policy, e in ours.items()}, "paired": paired}
    return out


def _success_cell(agg: dict) -> str:
    lo, hi = agg["success_ci"]
    seeds = ", ".join(f"{100 * rate:.1f}" for rate in agg["success_per_seed"])
    return f"{100 * agg['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({seeds})"


def beside_markdown(beside: dict) -> str:
    """The tables of ``beside_singlib``: success of both libraries' policies, then the paired tests."""
    lines = ["", "## Beside singlib's agents (the same evaluation scenes)", "",
             "Success % [95 % Wilson interval over all episodes] (each seed's rate); singlib's agents as the run "
             "trained them, d3rlpy's for the epochs above.", "",
             "| policy | best of validation | last epoch | fell % (best) |", "|---|---|---|---|"]
    best, last = beside["best"], beside["last"]
    for library in ("singlib", "d3rlpy"):
        # a fixed order, so that the table read back from summary.json (whose keys are sorted) is the same table
        order = [*LEARNED_POLICIES, *BEYOND_POLICIES] if library == "singlib" else sorted(best[library])
        for policy in (p for p in order if p in best[library]):
            agg = best[library][policy]
            name = POLICY_LABELS[policy] if library == "singlib" else policy
            lines.append(f"| {library} {name} | {_success_cell(agg)} | {_success_cell(last[library][policy])} | "
                         f"{100 * agg['fell_rate']:.1f} |")
    for which in ("best", "last"):
        lines += ["", f"d3rlpy minus singlib, {'best of validation' if which == 'best' else 'last epoch'}: the "
                  "training seed is the unit (docs/evidence.md): the difference of the means over seeds with its 95 % "
                  "two-level bootstrap interval (seeds, then scenes) and Welch's t-test over seeds; McNemar's test on "
                  "the (scene, seed) pairs, seed k with seed k, is about these very agents only:", "",
                  "| d3rlpy | singlib | seeds | difference (points) [95 % CI] | Welch p (seeds) "
                  "| McNemar p ((scene, seed) pairs) |", "|---|---|---|---|---|---|"]
        for r in beside[which]["paired"]:
            lo, hi = r["ci"]
            lines.append(f"| {r['d3rlpy']} | {POLICY_LABELS[r['singlib']]} | {r['seeds_a']} vs {r['seeds_b']} | "
                         f"{100 * r['difference']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] | "
                         f"{p_value_text(r['p_seeds'])} | {p_value_text(r['scene_pairs']['p'])} |")
    return "\n".join(lines) + "\n"


def summary_text(summary: dict) -> str:
    """summary.md from summary.json's dict: d3rlpy's runs, then (where the run had them) singlib's agents beside."""
    text = summary_markdown(summary["runs"], summary["episodes"])
    if "beside_singlib" in summary:
        text += beside_markdown(summary["beside_singlib"])
    return text


def quiet_d3rlpy() -> None:
    """d3rlpy logs every dataset at level info and warns at every epoch's fit that the networks are already built
    (they are: the loop fits one epoch a call); keep its errors only."""
    import logging

    import structlog  # d3rlpy's logger, only in the d3rlpy venv

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.ERROR))


def rederive(out: Path, paper: Path, beyond: Path) -> int:
    """summary.json and summary.md written again from ``out``'s runs (``*/result.json``, in folder order: seed k
    is the k-th of its group) and singlib's records: after a statistic changed or singlib's agents gained seeds."""
    summary = read_json(out / "summary.json", "d3rlpy summary")
    results = [read_json(path, "d3rlpy run result") for path in sorted(out.glob("*/result.json"))]
    summary["runs"] = summarize_runs(results)
    summary["beside_singlib"] = beside_singlib(results, singlib_agents(paper, beyond))
    atomic_write_json(out / "summary.json", summary, digest=True)
    atomic_write_text(out / "summary.md", summary_text(summary), digest=True)
    seal(out)
    print(f"rewrote {out / 'summary.json'} and summary.md")
    return 0


# --- the command ---------------------------------------------------------------------------------------------------

def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", default=None, help="a `singlib reproduce --out` folder: its dataset/ and "
                        "autoencoder.pt (default: none; or give --dataset and --autoencoder)")
    parser.add_argument("--dataset", default=None, help="a `singlib collect` folder (default: RUN/dataset)")
    parser.add_argument("--autoencoder", default=None, help="a `singlib train-ae` model (default: RUN/autoencoder.pt)")
    parser.add_argument("--out", required=True, help="results folder; a second call resumes every run")
    parser.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS), choices=ALGORITHMS,
                        help="(default: %(default)s)")
    parser.add_argument("--rewards", nargs="+", default=list(REWARD_TARGETS), choices=REWARD_TARGETS,
                        help="reward schemes of TD3+BC, IQL and CQL (default: %(default)s)")
    parser.add_argument("--imitate", nargs="+", default=list(IMITATION_TARGETS), choices=IMITATION_TARGETS,
                        help="the heuristics BC imitates (default: %(default)s)")
    parser.add_argument("--seeds", nargs="+", type=int, default=list(REPRODUCTION.seeds),
                        help="(default: %(default)s)")
    parser.add_argument("--epochs", type=int, default=PAPER.epochs, help="passes over the transitions "
                        "(default: %(default)s, the paper's)")
    parser.add_argument("--batch-size", type=int, default=PAPER.batch_size, help="(default: %(default)s, the paper's)")
    parser.add_argument("--validation-scenes", type=int, default=REPRODUCTION.validation_scenes,
                        help="validation scenes scored after every epoch; 0: keep the last (default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=REPRODUCTION.episodes,
                        help="evaluation scenes (default: %(default)s)")
    parser.add_argument("--bench-steps", type=int, default=200,
                        help="gradient steps timed per algorithm for bench.json; 0: no benchmark (default: "
                             "%(default)s)")
    parser.add_argument("--bench-only", action="store_true", help="write bench.json and stop")
    parser.add_argument("--rederive", nargs=2, metavar=("PAPER", "BEYOND"), default=None,
                        help="write --out's summary.json and summary.md again from its runs' result.json and "
                             "singlib's records (e.g. results/paper results/beyond), training and evaluating nothing; "
                             "runs in the project's venv")
    args = parser.parse_args(argv)
    if args.rederive:
        return rederive(Path(args.out), *map(Path, args.rederive))
    if args.run is None and (args.dataset is None or args.autoencoder is None):
        parser.error("give --run, or both --dataset and --autoencoder")
    for flag, value, valid in (("--epochs", args.epochs, DDPGConfig.field_range("epochs")),
                               ("--batch-size", args.batch_size, DDPGConfig.field_range("batch_size")),
                               ("--validation-scenes", args.validation_scenes,
                                ReproductionConfig.field_range("validation_scenes")),
                               ("--episodes", args.episodes, ReproductionConfig.field_range("episodes")),
                               ("--bench-steps", args.bench_steps, Range(0, integer=True))):
        if valid.problem(value):
            parser.error(f"{flag} {valid.problem(value)}")
    dataset_dir = Path(args.dataset or Path(args.run) / "dataset")
    autoencoder = Path(args.autoencoder or Path(args.run) / "autoencoder.pt")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    quiet_d3rlpy()
    try:
        dataset, per_state = load_inputs(dataset_dir, autoencoder)
    except (FileNotFoundError, ValueError) as error:
        print(f"d3rlpy_baselines: {error}", file=sys.stderr)
        return 2
    actor_input = ActorInput(autoencoder)
    steps_per_epoch = math.ceil(len(dataset) / args.batch_size)
    reward_buffers = {s: make_buffer(episode_rows(dataset, per_state, s)) for s in args.rewards}
    imitation_buffers = {}
    if "bc" in args.algorithms:
        for policy in args.imitate:
            try:
                states, actions = heuristic_labels(dataset, policy, dataset_dir)
            except ValueError as error:     # a state without a target, or angles of another heuristic config
                print(f"d3rlpy_baselines: {dataset_dir}: {error}", file=sys.stderr)
                return 2
            imitation_buffers[policy] = imitation_buffer(per_state, states, actions)
    for scheme, buffer in reward_buffers.items():      # d3rlpy sees exactly singlib's N transitions
        check_same_transitions(buffer, dataset, per_state, scheme)
    if args.bench_steps:
        some_rewards = next(iter(reward_buffers.values()), None)
        buffers = {a: (next(iter(imitation_buffers.values())) if a == "bc" else some_rewards)
                   for a in args.algorithms}
        figures = bench({a: b for a, b in buffers.items() if b is not None}, args.bench_steps, args.batch_size,
                        per_state.shape[1])
        atomic_write_json(out / "bench.json", figures, digest=True)
        for name, seconds in figures["seconds_per_step"].items():
            print(f"[d3rlpy] {name:28s} {1e3 * seconds:7.2f} ms/step  "
                  f"x{figures['ratio_to_singlib_ddpg'][name]:.2f} singlib's DDPG", flush=True)
    if args.bench_only:
        seal(out)
        return 0
    results = []
    try:
        for algorithm_name in args.algorithms:
            targets = args.imitate if algorithm_name == "bc" else args.rewards
            for target in targets:
                buffer = imitation_buffers[target] if algorithm_name == "bc" else reward_buffers[target]
                for seed in args.seeds:
                    results.append(run_one(algorithm_name, target, seed, buffer, steps_per_epoch, args,
                                           actor_input, autoencoder, dataset.digest))
    except (FileNotFoundError, ValueError) as error:   # a run folder of other settings, or a damaged file in one
        print(f"d3rlpy_baselines: {error}", file=sys.stderr)
        return 2
    table = summarize_runs(results)
    summary = {"runs": table, "episodes": args.episodes, "gradient_steps": args.epochs * steps_per_epoch,
               "transitions": len(dataset)}
    trouble = None
    if args.run is not None and (Path(args.run) / "evaluations").is_dir():
        try:
            summary["beside_singlib"] = beside_singlib(results, singlib_agents(Path(args.run)))
        except (FileNotFoundError, ValueError) as error:       # d3rlpy's own summary is still written
            trouble = f"d3rlpy_baselines: not set beside singlib's agents: {error}"
    text = summary_text(summary)
    atomic_write_json(out / "summary.json", summary, digest=True)
    atomic_write_text(out / "summary.md", text, digest=True)
    seal(out)                  # the finished runs: one SHA256SUMS a folder in place of the sidecars
    print(text)
    if trouble:
        print(trouble, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
