"""Every policy with a committed model on the 2D evaluation's scenes, played in the 3D twin and, the same actor, in 2D.

    OMP_NUM_THREADS=1 python experiments/twin_evaluation.py [--policies random es les rl_shipped ...] \
        [--episodes 200] [--out results/twin/evaluations] [--against results/paper/evaluations] [--report-only]

Needs PyBullet (``pip install "singlib[twin]"``) and, for the learned policies, torch. Each policy plays one episode
on each of the first --episodes evaluation scenes (``singlib.rollout.scene_seeds("evaluation", n, 1)``, the scenes
of every 2D evaluation) in ``singlib/Singulation3D-v0``, with ``singlib.rollout.run_episode``'s loop: the random
policy reseeded by the scene (so it pushes as it did in 2D until the worlds part), ES, LES and the learned actors
reading the twin's camera. The policies:

* ``random``, ``es``, ``les`` (no model);
* ``rl_shipped``, ``rl-es_shipped``, ``rl-les_shipped``: the actors shipped in ``singlib/models/`` (the seed-0
  agents of the paper run, stored as float16, behind the shipped float16 autoencoder);
* ``<policy>_<seed>``: every actor committed as ``results/{paper,beyond}/agents/<policy>_seed<seed>*/actor.pt``
  (with its digest beside it), behind the autoencoder that actor records (by digest).

Writes ``OUT/<name>.json`` (the 3D evaluation) and ``OUT/2d/<name>.json`` (the same actor in the 2D world, the
same loop, recomputed here so that both sides are the same file), each with its digest, in the form of ``singlib
evaluate``'s results (the summary of ``singlib.evaluation.summarize`` and one record per episode: scene seed,
pushes, ending, actions, rewards, and ``push_stats``: per push the target's displacement, its part along the push,
its turn and, in 3D, the largest tilt of a box on the table), the config (and the twin's), the wall and CPU
seconds. The 3D file's ``against_2d`` is the paired comparison with the 2D side (``singlib.evaluation.paired_runs``:
success 3D - 2D and the exact McNemar test over scenes); the 2D file's ``committed_2d`` says whether the committed
2D evaluation of the same name (--against) gives the same episodes (the same file: it must; another file, such as
the float32 actor the shipped one was made from: how many scenes differ). Then ``results/twin/results.json`` and
``results/twin/results.md`` (the 2D-vs-3D table and its answers, from the records alone; ``write_report``), and
both folders are sealed (``singlib.files.seal``: one ``SHA256SUMS`` a folder in place of the sidecars).

A policy whose file is there for the same arguments is not played again (one policy is a few minutes on one core);
a kept 3D file without push_stats (written before they were measured) gets them by replaying its recorded actions
in the twin (the same episodes, checked push by push; its timing is the original run's).
"""

from __future__ import annotations

import argparse
import functools
import itertools
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from singlib.agents import POLICY_LABELS, TRAINED_POLICIES, committed_autoencoder, make_policy, shipped_model
from singlib.config import REPRODUCTION, SingulationConfig
from singlib.env import SingulationEnv
from singlib.evaluation import load_results, paired_runs, save_results, summarize
from singlib.files import (atomic_save_npz, atomic_write_text, check_writable, file_digest, json_text, plain,
                           recorded_digest, seal)
from singlib.policies import HEURISTIC_POLICIES, HeuristicPolicy, RandomPolicy
from singlib.rollout import scene_seeds
from singlib.stats import mcnemar_test, seed_level_comparison, wilson_interval

try:
    from singlib.twin import Singulation3DEnv, TwinConfig, tilt_of, yaw_of
except ImportError as error:          # one line: the extra is missing
    sys.exit(f"twin_evaluation: {error}")

FORMAT = "singlib.twin_evaluation/1"
REPORT_FORMAT = "singlib.twin_results/1"
ROOT = Path(__file__).resolve().parents[1]
AGENT_ROOTS = (Path("results/paper/agents"), Path("results/beyond/agents"))
AGENT_DIR = re.compile(r"^(?P<policy>[a-z-]+)_seed(?P<seed>\d+)(?:_lambda(?P<weight>[0-9.]+))?$")
SHIPPED = ("rl", "rl-es", "rl-les")

MISSED = 0.005
"""A push misses when the target's centre moves less than this (m)."""
SLID = 0.5
"""A push slides past the target when the target moves at least MISSED but its displacement along the push
direction is less than this fraction of the push distance d (the finger's end point is d past the target's
centre, so a push that carries the target moves it about d or more along the push)."""
OVERSHOT = 0.01
"""A push overshoots when the target slides on more than this (m) past where the finger leaves it: its
displacement along the push beyond d + finger_size / 2 + the target's half extent along the push."""
TIPPED_DEG = 10.0
"""A box is tipped when its own vertical axis is farther than this from the world's (degrees; 3D only)."""
ENDINGS = ("singulated", "fell", "invalid", "max_steps")
KINDS = ("missed", "slid_past", "overshot", "tipped")


# --- the policies ---------------------------------------------------------------------------------------------
def relative(path: Path) -> str:
    """A path as a user reads it: relative to the repository where it is inside it."""
    path = Path(path).resolve()
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name


def learned_actors() -> dict[str, dict]:
    """The learned actors there are: {name: spec}, spec = policy (a TRAINED_POLICIES name), seed (the training
    seed), model (a path relative to the repository), note. The shipped ones first, then the committed run actors
    (an ``actor.pt`` with a recorded digest: a sidecar, or a line in its folder's SHA256SUMS), by policy and seed."""
    actors = {}
    for policy in SHIPPED:
        actors[f"{policy}_shipped"] = {"policy": policy, "seed": 0, "model": relative(shipped_model(policy)),
                                       "note": "shipped (float16), the paper run's seed-0 agent"}
    found = []
    for root in AGENT_ROOTS:
        for folder in sorted((ROOT / root).glob("*_seed*")):
            match = AGENT_DIR.match(folder.name)
            actor = folder / "actor.pt"
            if not (match and match["policy"] in TRAINED_POLICIES and actor.exists()
                    and recorded_digest(actor) is not None):
                continue
            found.append((match["policy"], int(match["seed"]), match["weight"], actor))
    for policy, seed, weight, actor in sorted(found, key=lambda f: (TRAINED_POLICIES.index(f[0]), f[1], f[2] or "")):
        name = f"{policy}_{seed}" if f"{policy}_{seed}" not in actors else f"{policy}_{seed}_lambda{weight}"
        actors[name] = {"policy": policy, "seed": seed, "model": relative(actor),
                        "note": f"{relative(actor.parent)}" + (f" (lambda {weight})" if weight else "")}
    return actors


def available_policies() -> dict[str, dict]:
    """Every policy this script can play: {name: spec}; the heuristic ones have no model."""
    fixed = {name: {"policy": name, "seed": None, "model": None, "note": "no model"} for name in HEURISTIC_POLICIES}
    return {**fixed, **learned_actors()}


def make(spec: dict, config: SingulationConfig):
    """The policy of a spec (``available_policies``'s)."""
    if spec["model"] is None:
        return RandomPolicy() if spec["policy"] == "random" else HeuristicPolicy(local=spec["policy"] == "les",
                                                                                  config=config)
    return make_policy(spec["policy"], config, model=str(ROOT / spec["model"]))


def model_facts(spec: dict) -> dict:
    """The model a learned spec plays: its file (relative), digest, and the autoencoder digest it records."""
    if spec["model"] is None:
        return {}
    from singlib.ddpg_training import load_actor              # torch, only for a learned policy

    path = ROOT / spec["model"]
    _, _, extra = load_actor(path)
    recorded = extra.get("autoencoder_path")
    return {"model": spec["model"], "model_digest": file_digest(path), "training_seed": spec["seed"],
            "model_note": spec["note"], "autoencoder_digest": extra.get("autoencoder_digest"),
            "autoencoder": relative(Path(recorded)) if recorded else relative(shipped_model("autoencoder"))}


def identity(name: str, spec: dict, world: str, episodes: int, config: SingulationConfig, twin: TwinConfig) -> dict:
    """What a kept result must match to be reused. The 3D identity is the one the heuristics' first records had."""
    keys = {"format": FORMAT, "policy": name, "episodes": episodes, "seed": REPRODUCTION.evaluation_seed,
            "config": config.to_dict()}
    if spec["model"] is not None:
        keys.update(kind=spec["policy"], model=spec["model"], model_digest=file_digest(ROOT / spec["model"]))
    if world == "3d":
        keys["twin_config"] = twin.to_dict()
    return plain(keys)


# --- one episode, measured ------------------------------------------------------------------------------------
class Replay:
    """A policy that plays the recorded actions of one episode record (``reset`` checks the scene)."""

    def __init__(self, record: dict):
        self.record, self.k = record, 0

    def reset(self, seed):
        if seed != self.record["scene_seed"]:
            raise ValueError(f"replay of scene {self.record['scene_seed']} asked for scene {seed}")
        self.k = 0

    def act(self, visual_state, info):
        action = np.asarray(self.record["actions"][self.k], dtype=np.float32)
        self.k += 1
        return action


def tilts(env) -> tuple[float, float] | tuple[None, None]:
    """(largest tilt of a box on the table, the target's tilt) in degrees in the twin; (None, None) in 2D, whose
    boxes cannot tip. The target's is 0 once it has left the table."""
    sim = env.sim
    if not hasattr(sim, "bodies"):
        return None, None
    angles = [math.degrees(tilt_of(sim.pose(i)[1])) if sim.on_table[i] else 0.0 for i in range(len(sim.bodies))]
    return max(angles), angles[0]


def target_yaw(env) -> float | None:
    """The target's yaw (rad): the body's in 3D (None once it has left the table), the box's in 2D."""
    sim = env.sim
    if hasattr(sim, "bodies"):
        return yaw_of(sim.pose(0)[1]) if sim.on_table[0] else None
    return sim.boxes()[0].yaw


def push_measures(before: dict, after: dict, yaws: tuple, env, config: SingulationConfig) -> dict:
    """One push's outcome from the infos before and after it (target's footprint centre, in m) and the world:
    moved_mm (the target's displacement), along_mm (its part along the push direction), distance_mm (the push's d),
    overshoot_mm (along minus d + finger_size / 2 + the target's half extent along the push: how far it slid on
    past where a finger that carried it would leave it),
    turned_deg (its yaw change; None if it left the table), max_tilt_deg and target_tilt_deg (3D; None in 2D),
    invalid (the finger landed on a box: nothing moved)."""
    (x0, y0, yaw0, half_length, half_width, _), (x1, y1, *_) = before["boxes"][0], after["boxes"][0]
    theta, distance = after["push"]["theta"], after["push"]["distance"]
    dx, dy = x1 - x0, y1 - y0
    max_tilt, target_tilt = tilts(env)
    turned = None if None in yaws else math.degrees(math.remainder(yaws[1] - yaws[0], 2 * math.pi))
    def r(v):
        return None if v is None else round(float(v), 3)

    along = dx * math.cos(theta) + dy * math.sin(theta)
    extent = half_length * abs(math.cos(theta - yaw0)) + half_width * abs(math.sin(theta - yaw0))
    overshoot = along - (distance + config.finger_size / 2 + extent)
    return {"moved_mm": r(1000 * math.hypot(dx, dy)), "along_mm": r(1000 * along),
            "distance_mm": r(1000 * distance), "overshoot_mm": r(1000 * overshoot),
            "turned_deg": r(turned), "max_tilt_deg": r(max_tilt),
            "target_tilt_deg": r(target_tilt), "invalid": after["terminal"] == "invalid"}


def play(env, policy, scene_seed: int) -> dict:
    """``singlib.rollout.run_episode(env, policy, scene_seed, record_heuristics=False)``'s episode and record, with
    ``push_stats`` (one ``push_measures`` per push) added; measuring reads the world and changes nothing."""
    policy.reset(scene_seed)
    _, info = env.reset(seed=scene_seed)
    actions, rewards, stats = [], [], []
    done = False
    while not done:
        yaw = target_yaw(env)
        action = np.asarray(policy.act(info["visual_state"], info), dtype=np.float32)
        before = info
        _, reward, terminated, truncated, info = env.step(action)
        stats.append(push_measures(before, info, (yaw, target_yaw(env)), env, env.config))
        actions.append(action.tolist())
        rewards.append(reward)
        done = terminated or truncated
    return {"scene_seed": scene_seed, "pushes": info["pushes"], "terminal": info["terminal"], "actions": actions,
            "rewards": rewards, "push_stats": stats}


def new_env(world: str, config: SingulationConfig, twin: TwinConfig):
    return Singulation3DEnv(config, twin=twin) if world == "3d" else SingulationEnv(config)


def evaluate_in(world: str, name: str, spec: dict, episodes: int, config: SingulationConfig,
                twin: TwinConfig) -> dict:
    """One episode of the policy on each of the first ``episodes`` evaluation scenes in a world ('2d', '3d')."""
    env = new_env(world, config, twin)
    policy = make(spec, config)
    seeds = scene_seeds("evaluation", episodes, REPRODUCTION.evaluation_seed)
    wall, cpu = time.perf_counter(), time.process_time()
    records = []
    for i, seed in enumerate(seeds):
        records.append(play(env, policy, seed))
        if (i + 1) % 50 == 0:
            print(f"  {name} ({world}): {i + 1}/{episodes} episodes, {time.perf_counter() - wall:.0f} s", flush=True)
    env.close()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    pushes = sum(r["pushes"] for r in records)
    where = "3D twin (singlib/Singulation3D-v0)" if world == "3d" else "2D world (singlib/Singulation-v0)"
    return {**identity(name, spec, world, episodes, config, twin), **model_facts(spec), "world": where,
            "scene_set": "evaluation", **summarize(records), "pushes": pushes, "seconds": wall, "cpu_seconds": cpu,
            "seconds_per_push": wall / pushes, "cpu_seconds_per_push": cpu / pushes, "records": records}


def add_push_stats(results: dict, config: SingulationConfig, twin: TwinConfig) -> dict:
    """A kept 3D evaluation without push_stats, replayed from its recorded actions in the twin: the same results
    with every record's push_stats. ValueError if a replay does not give the recorded episode."""
    env = new_env("3d", config, twin)
    records = []
    for record in results["records"]:
        replayed = play(env, Replay(record), record["scene_seed"])
        same = all(replayed[k] == record[k] for k in ("pushes", "terminal", "actions", "rewards"))
        if not same:
            raise ValueError(f"{results['policy']}: the replay of scene {record['scene_seed']} is not its episode")
        records.append({**record, "push_stats": replayed["push_stats"]})
    env.close()
    return {**results, "records": records, "push_stats_from": "a replay of the recorded actions (the same episodes)"}


def against_2d(results: dict, flat: dict, path: Path) -> dict:
    """The paired comparison of a 3D evaluation with a 2D one of the same actor on the same scenes."""
    n = results["episodes"]
    flat_first = {**flat, "records": flat["records"][:n]}
    test = paired_runs([results], [flat_first], "3D twin", "2D world")
    return {"file": relative(path), "success_rate_2d": summarize(flat_first["records"])["success_rate"], **test}


def committed_check(flat: dict, name: str, spec: dict, folder: Path) -> dict | None:
    """Whether the committed 2D evaluation of this policy played the same episodes as this 2D run: its file, the
    model it names, the scenes whose ending or pushes differ. None where there is none. The evaluation is looked
    for beside a committed actor's records (``results/<run>/evaluations`` for ``results/<run>/agents/...``: the
    agents beyond the paper have theirs in results/beyond), else in ``folder``."""
    stem = spec["policy"] if spec["model"] is None else f"{spec['policy']}_{spec['seed']}"
    model = Path(spec["model"]) if spec["model"] else None
    if model is not None and len(model.parts) > 3 and model.parts[-3] == "agents":
        folder = ROOT / model.parent.parent.parent / "evaluations"
    path = folder / f"{stem}.json"
    if not path.exists():
        return None
    committed = load_results(path)
    pairs = list(zip(committed["records"], flat["records"], strict=False))
    differ = sum(a["scene_seed"] != b["scene_seed"] or a["terminal"] != b["terminal"] or a["pushes"] != b["pushes"]
                 for a, b in pairs)
    same_actions = all(a["actions"] == b["actions"] for a, b in pairs)
    model = committed.get("model")
    return {"file": relative(path), "model": "/".join(Path(model).as_posix().split("/")[-3:]) if model else None,
            "success_rate": committed["success_rate"], "scenes": len(pairs), "differing_scenes": differ,
            "same_actions": same_actions}


# --- the report -----------------------------------------------------------------------------------------------
def episode_kinds(record: dict) -> dict:
    """Which push kinds an episode had: {kind: number of its pushes of that kind}."""
    counts = dict.fromkeys(KINDS, 0)
    for s in record.get("push_stats", ()):
        if s["invalid"]:
            continue
        if s["moved_mm"] < 1000 * MISSED:
            counts["missed"] += 1
        elif s["along_mm"] < SLID * s["distance_mm"]:
            counts["slid_past"] += 1
        if s["overshoot_mm"] > 1000 * OVERSHOT:
            counts["overshot"] += 1
        if s["max_tilt_deg"] is not None and s["max_tilt_deg"] > TIPPED_DEG:
            counts["tipped"] += 1
    return counts


def push_summary(results: dict) -> dict:
    """Pushes and each kind's count and share of them over a whole evaluation; median |turn| of the target."""
    pushes = sum(len(r["push_stats"]) for r in results["records"])
    counts = dict.fromkeys(KINDS, 0)
    for r in results["records"]:
        for kind, n in episode_kinds(r).items():
            counts[kind] += n
    turns = [abs(s["turned_deg"]) for r in results["records"] for s in r["push_stats"] if s["turned_deg"] is not None]
    return {"pushes": pushes, **{k: counts[k] for k in KINDS}, **{f"{k}_share": counts[k] / pushes for k in KINDS},
            "median_abs_turn_deg": float(np.median(turns)) if turns else None}


def discordant(flat: dict, twin: dict) -> dict:
    """The scenes won in one world and lost in the other: for each side (won_2d_lost_3d, won_3d_lost_2d) the
    number of scenes, the losing world's endings, and how many of them had at least one push of each kind in
    each world."""
    out = {}
    for key, winner, loser in (("won_2d_lost_3d", flat, twin), ("won_3d_lost_2d", twin, flat)):
        rows = [(w, lose) for w, lose in zip(winner["records"], loser["records"], strict=True)
                if w["terminal"] == "singulated" and lose["terminal"] != "singulated"]
        endings = {e: sum(lose["terminal"] == e for _, lose in rows) for e in ENDINGS}
        with_kind = {}
        for world, side in (("2d", 0 if winner is flat else 1), ("3d", 1 if winner is flat else 0)):
            with_kind[world] = {k: sum(episode_kinds(pair[side])[k] > 0 for pair in rows) for k in KINDS}
        out[key] = {"scenes": len(rows), "losing_endings": endings, "with_kind": with_kind,
                    "scene_seeds": [w["scene_seed"] for w, _ in rows]}
    return out


def sign_test(differences) -> float:
    """The exact two-sided sign test of per-seed differences (unit: training seeds; zeros left out): 1.0 with none."""
    up, down = sum(d > 0 for d in differences), sum(d < 0 for d in differences)
    n = up + down
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(up, down) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


@functools.cache
def committed_copy(digest: str | None) -> str | None:
    """A committed run's autoencoder with this short digest (``singlib.agents.committed_autoencoder``), relative;
    else None."""
    found = committed_autoencoder(digest, ROOT / "results")
    return relative(found) if found is not None else None


def played_autoencoder(path: str | None, digest: str | None) -> dict:
    """The autoencoder an actor was played behind, as the report names it: the file its evaluation records, or,
    where that one is not committed (a run's folder), the committed copy with the same digest (the same bytes)."""
    if path is not None and not committed_file(path) and committed_copy(digest) is not None:
        path = committed_copy(digest)
    return {"autoencoder": path, "autoencoder_digest": digest, "autoencoder_committed": committed_file(path)}


def committed_file(path: str | None) -> bool | None:
    """Whether a file (relative to the repository) is committed there (git knows it); None for no file or no git."""
    if path is None:
        return None
    try:
        done = subprocess.run(["git", "ls-files", "--error-unmatch", path], cwd=ROOT, capture_output=True, check=False)
    except OSError:
        return None
    return done.returncode == 0


def actor_pair(a: dict, b: dict) -> dict:
    """Two fixed actors on the same scenes in one world: a - b and the exact McNemar test (unit: scenes)."""
    wins_a = [r["terminal"] == "singulated" for r in a["records"]]
    wins_b = [r["terminal"] == "singulated" for r in b["records"]]
    only_a = sum(x and not y for x, y in zip(wins_a, wins_b, strict=True))
    only_b = sum(y and not x for x, y in zip(wins_a, wins_b, strict=True))
    return {"difference": (sum(wins_a) - sum(wins_b)) / len(wins_a), "only_a": only_a, "only_b": only_b,
            "p": mcnemar_test(only_a, only_b), "pairs": len(wins_a)}


def build_report(folder: Path, specs: dict[str, dict], committed: Path) -> dict:
    """The report's numbers from the records in ``folder`` (3D) and ``folder/2d`` (2D): one row per policy with
    both evaluations, the rankings, the shaping comparisons, the failure modes, and what was not evaluated."""
    rows = []
    for name, spec in specs.items():
        path3, path2 = folder / f"{name}.json", folder / "2d" / f"{name}.json"
        if not (path3.exists() and path2.exists()):
            continue
        twin, flat = load_results(path3), load_results(path2)
        if [r["scene_seed"] for r in twin["records"]] != [r["scene_seed"] for r in flat["records"]]:
            raise ValueError(f"{name}: the 2D and 3D evaluations met different scenes")
        n = twin["episodes"]
        pair = paired_runs([twin], [flat], "3D twin", "2D world")
        row = {"name": name, "policy": spec["policy"], "label": POLICY_LABELS[spec["policy"]], "seed": spec["seed"],
               "model": spec["model"], "model_digest": twin.get("model_digest"), "note": spec["note"],
               **played_autoencoder(twin.get("autoencoder"), twin.get("autoencoder_digest")),
               "episodes": n, "file_3d": relative(path3), "file_2d": relative(path2)}
        for world, res in (("2d", flat), ("3d", twin)):
            wins = res["terminal_counts"]["singulated"]
            row[world] = {"success_rate": res["success_rate"], "success_ci": list(wilson_interval(wins, n)),
                          "endings": {e: res["terminal_counts"][e] for e in ENDINGS},
                          "mean_pushes": res["mean_pushes"], "seconds": res["seconds"],
                          "cpu_seconds": res["cpu_seconds"], "seconds_per_push": res["seconds_per_push"],
                          "push_kinds": push_summary(res)}
        row["paired"] = {"unit": "scenes", **pair}
        row["discordant"] = discordant(flat, twin)
        row["committed_2d"] = flat.get("committed_2d")
        rows.append(row)
    by_name = {r["name"]: r for r in rows}

    def order(world):
        return sorted(by_name, key=lambda k: (-by_name[k][world]["success_rate"], k))

    def records(name, world):
        return load_results(folder / (f"{name}.json" if world == "3d" else f"2d/{name}.json"))

    # consecutive actors of each world's order: does the next one differ from it on the same scenes (actor level)
    steps = {}
    for world in ("2d", "3d"):
        ranked = order(world)
        steps[world] = [{"a": a, "b": b, "unit": "scenes (these two actors)",
                         **actor_pair(records(a, world), records(b, world))} for a, b in itertools.pairwise(ranked)]
    # the tiers: each heuristic against each learned actor, scene-paired in each world (actor level)
    tier_tests = [{"a": h, "b": a, "unit": "scenes (these two actors)",
                   **{w: actor_pair(records(h, w), records(a, w)) for w in ("2d", "3d")}}
                  for h in ("es", "les") if h in by_name for a in by_name if by_name[a]["seed"] is not None]
    # shaping: the seed-0 actors of RL, RL-ES, RL-LES (the shipped ones), scene-paired in each world
    shaping = []
    for shaped in ("rl-es_shipped", "rl-les_shipped"):
        if shaped in by_name and "rl_shipped" in by_name:
            shaping.append({"a": shaped, "b": "rl_shipped", "unit": "scenes (single actors: no method claim)",
                            **{w: actor_pair(records(shaped, w), records("rl_shipped", w)) for w in ("2d", "3d")}})
    # methods: seed-level only where both have >= 2 training seeds (the shipped seed-0 actor counts for seed 0)
    methods = {}
    for r in rows:
        if r["seed"] is not None:
            methods.setdefault(r["policy"], {})[r["seed"]] = r["name"]
    method_tests, single = [], []
    names = list(methods)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if len(methods[a]) >= 2 and len(methods[b]) >= 2:
                test = {"a": a, "b": b, "unit": "training seeds", "seeds_a": sorted(methods[a]),
                        "seeds_b": sorted(methods[b])}
                for w in ("2d", "3d"):
                    outcomes = [[[rec["terminal"] == "singulated" for rec in records(n, w)["records"]]
                                 for n in methods[m].values()] for m in (a, b)]
                    test[w] = seed_level_comparison(*[[np.array(o, float) for o in side] for side in outcomes])
                method_tests.append(test)
            else:
                single.append({"a": a, "b": b, "seeds_a": sorted(methods[a]), "seeds_b": sorted(methods[b])})
    # the change 3D - 2D per method over its seeds
    change = {}
    for m, s in methods.items():
        per_seed = [by_name[s[k]]["paired"]["difference"] for k in sorted(s)]
        change[m] = {"seeds": sorted(s), "per_seed": per_seed, "mean": float(np.mean(per_seed)),
                     "p_sign": sign_test(per_seed), "p_sign_floor": sign_test([1.0] * len(per_seed))}
    # failure modes pooled over policies
    pooled = {}
    for world in ("2d", "3d"):
        pushes = sum(r[world]["push_kinds"]["pushes"] for r in rows)
        pooled[world] = {"pushes": pushes, **{k: sum(r[world]["push_kinds"][k] for r in rows) for k in KINDS},
                         "endings": {e: sum(r[world]["endings"][e] for r in rows) for e in ENDINGS}}
    lost_3d = {"scenes": sum(r["discordant"]["won_2d_lost_3d"]["scenes"] for r in rows),
               **{f"{k}_in_3d": sum(r["discordant"]["won_2d_lost_3d"]["with_kind"]["3d"][k] for r in rows)
                  for k in KINDS},
               **{f"{k}_in_2d": sum(r["discordant"]["won_2d_lost_3d"]["with_kind"]["2d"][k] for r in rows)
                  for k in KINDS},
               "endings_3d": {e: sum(r["discordant"]["won_2d_lost_3d"]["losing_endings"][e] for r in rows)
                              for e in ENDINGS}}
    lost_2d = {"scenes": sum(r["discordant"]["won_3d_lost_2d"]["scenes"] for r in rows),
               **{f"{k}_in_2d": sum(r["discordant"]["won_3d_lost_2d"]["with_kind"]["2d"][k] for r in rows)
                  for k in KINDS},
               **{f"{k}_in_3d": sum(r["discordant"]["won_3d_lost_2d"]["with_kind"]["3d"][k] for r in rows)
                  for k in KINDS},
               "endings_2d": {e: sum(r["discordant"]["won_3d_lost_2d"]["losing_endings"][e] for r in rows)
                              for e in ENDINGS}}
    evaluated = {p: sorted(s) for p, s in methods.items()}
    seeds_found = {p: sorted({int(m["seed"]) for root in AGENT_ROOTS
                              for d in (ROOT / root).glob(f"{p}_seed*") if (m := AGENT_DIR.match(d.name))
                              and m["policy"] == p}) for p in TRAINED_POLICIES}
    missing = {p: [s for s in seeds if s not in evaluated.get(p, [])] for p, seeds in seeds_found.items()}
    return {"format": REPORT_FORMAT, "thresholds": {"missed_mm": 1000 * MISSED, "slid_past_fraction": SLID,
                                                    "overshot_mm": 1000 * OVERSHOT, "tipped_deg": TIPPED_DEG},
            "rows": rows, "order_2d": order("2d"), "order_3d": order("3d"), "steps": steps,
            "heuristic_vs_learned": tier_tests, "shaping": shaping,
            "method_tests": method_tests, "single_actor_pairs": single, "change_by_method": change,
            "pooled": pooled, "won_2d_lost_3d": lost_3d, "won_3d_lost_2d": lost_2d,
            "not_evaluated": {p: s for p, s in missing.items() if s},
            "seeds_with_records": seeds_found, "committed_against": relative(committed)}


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def p_text(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def label(row: dict) -> str:
    if row["seed"] is None:
        return row["label"]
    return f"{row['label']} seed {row['seed']}" + (" (shipped)" if row["name"].endswith("_shipped") else "")


def report_markdown(report: dict) -> str:
    """results/twin/results.md from the report (``build_report``): every number from the records."""
    rows = {r["name"]: r for r in report["rows"]}
    th = report["thresholds"]
    n = report["rows"][0]["episodes"]
    lines = ["# Every policy in both worlds: the 2D world and its 3D twin", "",
             "Generated by `experiments/twin_evaluation.py` from the records in `results/twin/evaluations/` (3D) "
             "and `results/twin/evaluations/2d/` (the same actor in 2D, the same loop, recomputed); do not edit by "
             f"hand. Each policy played one episode on each of the same {n} evaluation scenes in each world. "
             "Success with its 95 % Wilson interval over scenes; 3D − 2D with the exact McNemar test over the "
             f"{n} paired scenes (unit: scenes, one fixed actor: a claim about that actor, not its method).", "",
             "## The table", "",
             "| policy | 2D success % [95 % CI] | 3D success % [95 % CI] | 3D − 2D (points) | won only in 3D / "
             "only in 2D | McNemar p (scenes) | 2D endings s/f/i/m | 3D endings s/f/i/m | 3D wall s (s/push) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        e2, e3 = r["2d"]["endings"], r["3d"]["endings"]
        ci2, ci3 = r["2d"]["success_ci"], r["3d"]["success_ci"]
        lines.append(f"| {label(r)} | {pct(r['2d']['success_rate'])} [{pct(ci2[0])}, {pct(ci2[1])}] | "
                     f"{pct(r['3d']['success_rate'])} [{pct(ci3[0])}, {pct(ci3[1])}] | "
                     f"{100 * r['paired']['difference']:+.1f} | {r['paired']['only_a']} / {r['paired']['only_b']} | "
                     f"{p_text(r['paired']['p'])} | {'/'.join(str(e2[e]) for e in ENDINGS)} | "
                     f"{'/'.join(str(e3[e]) for e in ENDINGS)} | {r['3d']['seconds']:.0f} "
                     f"({r['3d']['seconds_per_push']:.2f}) |")
    lines += ["", "Endings: singulated / fell / invalid / max_steps (15 pushes). The 3D wall time is one core "
              "shared with other work; the 2D side of the same actor took "
              + ", ".join(f"{label(r)} {r['2d']['seconds']:.0f} s" for r in report["rows"]) + ".", ""]
    significant = [r for r in report["rows"] if r["paired"]["p"] < 0.05]
    lines += ["## Does each policy's success hold in 3D?", "",
              (f"{len(report['rows']) - len(significant)} of {len(report['rows'])} actors show no difference "
               "between the worlds at the 5 % level (McNemar over scenes)"
               + (": every one." if not significant else "; these do: " + ", ".join(
                   f"{label(r)} ({100 * r['paired']['difference']:+.1f} points, p {p_text(r['paired']['p'])})"
                   for r in significant) + ".")), ""]
    learned_rows = [r for r in report["rows"] if r["seed"] is not None]
    fixed_rows = [r for r in report["rows"] if r["seed"] is None]
    if learned_rows:
        up = sum(r["paired"]["difference"] > 0 for r in learned_rows)
        fixed_moves = ", ".join(format(100 * r["paired"]["difference"], "+.1f") for r in fixed_rows)
        lines += [f"Direction: {up} of the {len(learned_rows)} learned actors succeed more often in 3D than in 2D "
                  f"(3D − 2D from {100 * min(r['paired']['difference'] for r in learned_rows):+.1f} to "
                  f"{100 * max(r['paired']['difference'] for r in learned_rows):+.1f} points); the policies without a "
                  f"model move by {fixed_moves} points. "
                  f"Falls off the table, summed over the learned actors: 2D "
                  f"{sum(r['2d']['endings']['fell'] for r in learned_rows)}, 3D "
                  f"{sum(r['3d']['endings']['fell'] for r in learned_rows)}.", ""]
    for m, c in report["change_by_method"].items():
        if len(c["seeds"]) >= 2:
            lines.append(f"- {POLICY_LABELS[m]} over its {len(c['seeds'])} actors (seeds "
                         f"{', '.join(map(str, c['seeds']))}): 3D − 2D per seed "
                         f"{', '.join(f'{100 * d:+.1f}' for d in c['per_seed'])} points (mean {100 * c['mean']:+.1f}); "
                         f"the exact sign test over these seeds gives p {c['p_sign']:.2f} (the smallest "
                         f"{len(c['seeds'])} seeds can give: {c['p_sign_floor']:.2f}), so no claim about the method is "
                         "made from them.")
    lines += ["", "## Does the ranking hold?", ""]
    for world, title in (("2d", "2D"), ("3d", "3D")):
        order = report[f"order_{world}"]
        lines.append(f"- Order in {title}: " + " ≥ ".join(f"{label(rows[k])} {pct(rows[k][world]['success_rate'])}"
                                                         for k in order) + ".")
    lines.append("")
    same = report["order_2d"] == report["order_3d"]
    moved = [k for i, k in enumerate(report["order_3d"]) if report["order_2d"].index(k) != i]
    heuristic = [k for k in rows if rows[k]["seed"] is None and k != "random"]
    learned = [k for k in rows if rows[k]["seed"] is not None]
    tiers = {}
    for world in ("2d", "3d"):
        s = {k: rows[k][world]["success_rate"] for k in rows}
        tiers[world] = (all(s[h] >= s[a] for h in heuristic for a in learned)
                        and all(s[a] > s["random"] for a in learned) if "random" in s and learned else None)
    lines.append(("The order is the same in both worlds." if same else
                  "The order changes: " + ", ".join(label(rows[k]) for k in moved) + " change places.")
                 + (" In both worlds ES and LES are at or above every learned actor and every learned actor is above "
                    "random." if tiers["2d"] and tiers["3d"] else
                    f" ES and LES at or above every learned actor, every learned actor above random: 2D "
                    f"{tiers['2d']}, 3D {tiers['3d']}."))
    tier = report["heuristic_vs_learned"]
    if tier:
        lines.append("- ES and LES against each learned actor on the same scenes (McNemar, unit: scenes, these "
                     "actors): "
                     + "; ".join(f"{w.upper()}: the heuristic ahead in {sum(t[w]['difference'] > 0 for t in tier)} "
                                 f"of {len(tier)} pairs, significantly (p < 0.05) in "
                                 f"{sum(t[w]['difference'] > 0 and t[w]['p'] < 0.05 for t in tier)}"
                                 for w in ("2d", "3d")) + ".")
    for world, title in (("2d", "2D"), ("3d", "3D")):
        sig = [s for s in report["steps"][world] if s["p"] < 0.05]
        lines.append(f"- Neighbours in the {title} order that differ on the same scenes (McNemar, unit: scenes, these "
                     "actors): " + ("; ".join(f"{label(rows[s['a']])} vs {label(rows[s['b']])} "
                                             f"{100 * s['difference']:+.1f} points, p {p_text(s['p'])}" for s in sig)
                                   if sig else "none") + "; every other neighbouring pair is within the scenes' noise "
                     "(p ≥ 0.05), so its place in the order is not established.")
    lines += ["", "## Does shaping's null effect hold?", ""]
    if report["shaping"]:
        lines.append("Single actors first: the shipped seed-0 actors (float16, of the first paper-schedule run) of "
                     "RL-ES and RL-LES against RL's, on the same scenes (McNemar, unit: scenes): a claim about these "
                     "actors, not about the methods (those are compared over training seeds below).")
        lines.append("")
        for s in report["shaping"]:
            a, b = rows[s["a"]], rows[s["b"]]
            lines.append(f"- {label(a)} − {label(b)}: 2D {100 * s['2d']['difference']:+.1f} points "
                         f"(p {p_text(s['2d']['p'])}), 3D {100 * s['3d']['difference']:+.1f} points "
                         f"(p {p_text(s['3d']['p'])}).")
        holds = all(s[w]["p"] >= 0.05 for s in report["shaping"] for w in ("2d", "3d"))
        lines += ["", ("As far as single actors can tell, it holds: no shaped actor differs from the RL actor of the "
                       "same seed in either world at the 5 % level." if holds else
                       "Single actors differ at the 5 % level in at least one world (above); with one actor a side "
                       "this is about these actors, not shaping.")]
    if report["method_tests"]:
        lines += ["", "Method comparisons over training seeds (Welch's t over the seeds' success rates; unit: "
                  "training seeds). The seeds are those with an actor file to play (the shipped seed-0 actors and "
                  "the committed ones), not every seed of the runs: in 2D, the answer over all of a run's seeds is "
                  "that run's own (results/paper/results.md, results/beyond/results.md).", ""]
        for t in report["method_tests"]:
            lines.append(f"- {POLICY_LABELS[t['a']]} (seeds {', '.join(map(str, t['seeds_a']))}) − "
                         f"{POLICY_LABELS[t['b']]} (seeds {', '.join(map(str, t['seeds_b']))}): " + ", ".join(
                             f"{w.upper()} {100 * t[w]['difference']:+.1f} points [{100 * t[w]['ci'][0]:+.1f}, "
                             f"{100 * t[w]['ci'][1]:+.1f}], p {p_text(t[w]['p'])}" for w in ("2d", "3d")) + ".")
    if report["single_actor_pairs"]:
        lines += ["", "No method claim for: " + "; ".join(
            f"{POLICY_LABELS[t['a']]} vs {POLICY_LABELS[t['b']]} (seeds {', '.join(map(str, t['seeds_a']))} vs "
            f"{', '.join(map(str, t['seeds_b']))})" for t in report["single_actor_pairs"])
                  + ": fewer than 2 training seeds a side."]
    pooled, l3, l2 = report["pooled"], report["won_2d_lost_3d"], report["won_3d_lost_2d"]
    lines += ["", "## Which failure modes appear only in 3D?", "",
              f"Push kinds, measured on every push from the target's footprint and, in 3D, the bodies' poses: a "
              f"*miss* moves the target less than {th['missed_mm']:.0f} mm; a push *slides past* the target when it "
              f"moves it at least that but less than {th['slid_past_fraction']:.1f} d along the push (the finger "
              f"ends d past the target's centre, so a push that carries the target moves it about d or more); a push "
              f"*overshoots* when the target slides on more than {th['overshot_mm']:.0f} mm past where a finger that "
              "carried it would leave it (d + half the finger + the target's half extent along the push); a "
              f"push *tips* a box when afterwards a box on the table leans more than {th['tipped_deg']:.0f}° from "
              "upright (3D only: the 2D world's boxes cannot tip).", "",
              "| world | pushes | missed | slid past | overshot | tipped | singulated | fell | invalid | max_steps |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for world, title in (("2d", "2D"), ("3d", "3D")):
        p = pooled[world]
        lines.append(f"| {title} (all policies) | {p['pushes']} | {p['missed']} ({pct(p['missed'] / p['pushes'])} %) "
                     f"| {p['slid_past']} ({pct(p['slid_past'] / p['pushes'])} %) | "
                     f"{p['overshot']} ({pct(p['overshot'] / p['pushes'])} %) | "
                     + (f"{p['tipped']} ({pct(p['tipped'] / p['pushes'])} %)" if world == "3d" else "—")
                     + " | " + " | ".join(str(p["endings"][e]) for e in ENDINGS) + " |")
    lines += ["", "| policy | world | pushes | missed | slid past | overshot | tipped | median target turn (°) |",
              "|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        for world, title in (("2d", "2D"), ("3d", "3D")):
            k = r[world]["push_kinds"]
            lines.append(f"| {label(r)} | {title} | {k['pushes']} | {k['missed']} | {k['slid_past']} | "
                         f"{k['overshot']} | "
                         + (str(k["tipped"]) if world == "3d" else "—")
                         + f" | {k['median_abs_turn_deg']:.1f} |")
    names = {"missed": "missed", "slid_past": "slid past", "overshot": "overshot", "tipped": "tipped"}
    lines += ["", f"Episodes won in one world and lost in the other (summed over the {len(report['rows'])} actors; a "
              "scene counts once per actor), and how many of them had at least one push of each kind in each world:",
              "", "| episodes | number | losing world's endings s/f/i/m | "
              + " | ".join(f"{names[k]} (3D / 2D)" for k in KINDS) + " |", "|---|---|---|" + "---|" * len(KINDS)]
    for key, title, ends in ((l3, "won in 2D, lost in 3D", "endings_3d"), (l2, "won in 3D, lost in 2D", "endings_2d")):
        lines.append(f"| {title} | {key['scenes']} | {'/'.join(str(key[ends][e]) for e in ENDINGS)} | "
                     + " | ".join(f"{key[k + '_in_3d']} / " + ("—" if k == "tipped" else str(key[k + "_in_2d"]))
                                  for k in KINDS) + " |")
    share = {w: {k: pooled[w][k] / pooled[w]["pushes"] for k in KINDS} for w in ("2d", "3d")}
    more = [k for k in KINDS if k != "tipped" and share["3d"][k] > share["2d"][k]]
    fewer = [k for k in KINDS if k != "tipped" and share["3d"][k] <= share["2d"][k]]
    only3d = [e for e in ENDINGS if pooled["3d"]["endings"][e] and not pooled["2d"]["endings"][e]]
    lines += ["", "Only in 3D: tipping (" + f"{pooled['3d']['tipped']} of {pooled['3d']['pushes']} pushes, "
              f"{pct(share['3d']['tipped'])} %), which the 2D world cannot produce"
              + (("; endings seen only in 3D: " + ", ".join(only3d)) if only3d else
                 "; no kind of ending occurs in 3D that does not occur in 2D") + ". "
              + ("More frequent in 3D than in 2D (share of pushes): " + ", ".join(
                  f"{names[k]} {pct(share['3d'][k])} % vs {pct(share['2d'][k])} %" for k in more) + ". "
                 if more else "")
              + ("Not more frequent in 3D: " + ", ".join(
                  f"{names[k]} {pct(share['3d'][k])} % vs {pct(share['2d'][k])} %" for k in fewer) + ". "
                 if fewer else "")
              + "Counts of pushes are descriptive (the pushes of one episode are not independent, and the policies "
              "push differently in each world); the tests above are over scenes.", ""]
    lines += ["## What was evaluated", ""]
    for r in report["rows"]:
        if r["model"]:
            c = r["committed_2d"]
            check = ("" if c is None else
                     f"; the committed 2D record {c['file']} " + (
                         "gives the same episodes" if c["differing_scenes"] == 0 and c["same_actions"] else
                         f"(of {c['model']}, success {pct(c['success_rate'])} %) differs from this 2D side on "
                         f"{c['differing_scenes']} of {c['scenes']} scenes (ending or pushes)"))
            encoder = (f"; behind the autoencoder `{r['autoencoder']}` (digest {r['autoencoder_digest']}"
                       + (", not committed: playing this actor again needs the run's folder" if
                          r["autoencoder_committed"] is False else "") + ")")
            lines.append(f"- {label(r)}: `{r['model']}` (digest {r['model_digest']}; {r['note']}){encoder}{check}.")
        else:
            c = r["committed_2d"]
            lines.append(f"- {label(r)}: no model" + ("" if c is None else (
                f"; the committed 2D record {c['file']} "
                + ("gives the same episodes" if c["differing_scenes"] == 0 and c["same_actions"] else
                   f"differs on {c['differing_scenes']} scenes"))) + ".")
    if report["not_evaluated"]:
        lines += ["", "Not evaluated (no committed actor): " + "; ".join(
            f"{POLICY_LABELS[p]} seeds {', '.join(map(str, s))}" for p, s in report["not_evaluated"].items()) + "."]
    return "\n".join(lines) + "\n"


def scene_views(config: SingulationConfig, twin: TwinConfig) -> dict[str, np.ndarray]:
    """The first evaluation scene as each world's camera sees it at the start: heightmap (m) and target mask of the
    2D world and of the twin's depth camera, and V of both ((image_size, image_size) each; float32, bool, float32), and
    its scene seed (an int64 array of one)."""
    seed = scene_seeds("evaluation", 1, REPRODUCTION.evaluation_seed)[0]
    views = {"scene_seed": np.array([seed], np.int64)}
    for world in ("2d", "3d"):
        env = new_env(world, config, twin)
        _, info = env.reset(seed=seed)
        views.update({f"heightmap_{world}": info["heightmap"].astype(np.float32),
                      f"target_mask_{world}": info["target_mask"].astype(bool),
                      f"visual_state_{world}": np.asarray(info["visual_state"], np.float32)})
        env.close()
    return views


def write_report(folder: Path, specs: dict[str, dict], committed: Path, out: Path) -> Path:
    """``build_report`` as ``out``/results.json and ``out``/results.md, each with its digest, and ``scene_views``
    as ``out``/scene.npz (notebook 12 shows it where PyBullet is missing)."""
    report = build_report(folder, specs, committed)
    atomic_save_npz(out / "scene.npz", scene_views(SingulationConfig(), TwinConfig()))
    atomic_write_text(out / "results.json", json_text(plain(report), indent=1), digest=True)
    atomic_write_text(out / "results.md", report_markdown(report), digest=True)
    return out / "results.md"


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


def run_policy(name: str, spec: dict, args, config: SingulationConfig, twin: TwinConfig) -> None:
    """Both worlds' evaluations of one policy, kept where they are there for the same arguments."""
    path2, path3 = args.out / "2d" / f"{name}.json", args.out / f"{name}.json"
    flat = None
    if path2.exists():
        kept = load_results(path2)
        if all(kept.get(k) == v for k, v in identity(name, spec, "2d", args.episodes, config, twin).items()):
            flat = kept
            print(f"{name} (2d): kept {relative(path2)}")
            if flat.get("committed_2d") is None:             # kept from before its committed record was found
                flat["committed_2d"] = committed_check(flat, name, spec, args.against)
                if flat["committed_2d"] is not None:
                    save_results(flat, path2)
    if flat is None:
        print(f"{name}: {args.episodes} episodes in the 2D world", flush=True)
        flat = evaluate_in("2d", name, spec, args.episodes, config, twin)
        flat["committed_2d"] = committed_check(flat, name, spec, args.against)
        save_results(flat, path2)
    twin_results = None
    if path3.exists():
        kept = load_results(path3)
        if all(kept.get(k) == v for k, v in identity(name, spec, "3d", args.episodes, config, twin).items()):
            twin_results = kept
            if not all("push_stats" in r for r in kept["records"]):
                print(f"{name} (3d): kept {relative(path3)}; replaying it for the push statistics", flush=True)
                twin_results = add_push_stats(kept, config, twin)
                twin_results["against_2d"] = against_2d(twin_results, flat, path2)
                save_results(twin_results, path3)
            else:
                print(f"{name} (3d): kept {relative(path3)}")
    if twin_results is None:
        print(f"{name}: {args.episodes} episodes in the twin", flush=True)
        twin_results = evaluate_in("3d", name, spec, args.episodes, config, twin)
        twin_results["against_2d"] = against_2d(twin_results, flat, path2)
        save_results(twin_results, path3)
    test = twin_results["against_2d"]
    print(f"{name}: success {100 * twin_results['success_rate']:.1f} % in 3D; {twin_results['pushes']} pushes in "
          f"{twin_results['seconds']:.0f} s ({twin_results['cpu_seconds']:.0f} s CPU, "
          f"{1000 * twin_results['seconds_per_push']:.0f} ms a push); 2D {100 * test['success_rate_2d']:.1f} % "
          f"({flat['seconds']:.0f} s), 3D - 2D {100 * test['difference']:+.1f} points (3D only {test['only_a']}, "
          f"2D only {test['only_b']}, McNemar p {test['p']:.3f})", flush=True)


def main(argv=None) -> int:
    specs = available_policies()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policies", nargs="+", default=list(specs), choices=list(specs))
    parser.add_argument("--episodes", type=int, default=REPRODUCTION.episodes)
    parser.add_argument("--out", type=Path, default=Path("results/twin/evaluations"))
    parser.add_argument("--against", type=Path, default=Path("results/paper/evaluations"),
                        help="the committed 2D evaluations to check the 2D side with (a committed actor is checked "
                             "against the evaluations beside its own records)")
    parser.add_argument("--report", type=Path, default=Path("results/twin"),
                        help="where results.json and results.md go (from every record in --out)")
    parser.add_argument("--report-only", action="store_true", help="write the report from the records, play nothing")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    try:
        check_writable(args.out, "twin evaluations", folder=True)
        check_writable(args.out / "2d", "2D evaluations", folder=True)
    except OSError as error:
        parser.error(str(error))
    config, twin = SingulationConfig(), TwinConfig()
    (args.out / "2d").mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        for name in args.policies:
            run_policy(name, specs[name], args, config, twin)
    report = write_report(args.out, specs, args.against, args.report)
    seal(args.out)                             # the finished folders: one SHA256SUMS a folder, not the sidecars
    seal(args.report, recursive=False)
    print(f"report: {relative(report)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
