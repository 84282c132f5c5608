"""What the validation cache buys: seconds per agent-epoch of validation, without and with it, side by side.

    OMP_NUM_THREADS=1 python benchmarks/bench_validation.py [--scenes 40] [--repeats 3]

Validates the shipped actors (rl, rl-es, rl-les, behind the shipped autoencoder) on ``--scenes`` validation
scenes with ``singlib.training.Validator`` twice, interleaved within every repeat so that the machine's load hits
both alike: uncached (every episode encodes its first image, as validation did before the cache) and cached
(the first actor input of every scene computed once, on the first call, then reused). Printed: CPU seconds per
agent-epoch (one actor on every scene) for each, the ratio, the projection to the reproduction's 200 scenes x 50
epochs x 9 agents, the one-off cost of filling the cache, and whether both gave every actor the same score.

Then why the rest is not cached, measured on the rl-les actor: where an episode's time goes (reset, the policy's
act, the env's step); how many of ``--copies`` episodes repeat exactly when they start from a deep copy of the
reset environment instead of a reset (a copied pymunk space has no contact cache); the largest difference
between the first actions of all scenes computed in one batched forward and one row at a time; and a reset's CPU
cost, drawn and settled against replayed from the scene memory (``SingulationEnv.remember_scenes``).

    OMP_NUM_THREADS=1 python benchmarks/bench_validation.py --baseline main [--scenes 40] [--repeats 3] [--rounds 3]

times validation as training runs it (cached) for the singlib of another commit and for this tree, alternating the
two in fresh processes (``--rounds`` each) so that both see the same machine load: CPU seconds an agent-epoch
(best of ``--repeats`` within a process, median over the rounds), their ratio, where an episode's time goes on
each side, and whether every actor got the same score on both.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

import singlib
from singlib.actor_input import ActorInput
from singlib.agents import LEARNED_POLICIES, LearnedPolicy, shipped_model
from singlib.env import SingulationEnv
from singlib.rollout import run_episode, scene_seeds
from singlib.training import Validator

# A --baseline from before ddpg.py was split has load_actor in singlib.ddpg. The file is looked for, not imported:
# an editable install would find this tree's module for a name the baseline's folder lacks.
if (Path(singlib.__file__).parent / "ddpg_training.py").exists():
    from singlib.ddpg_training import load_actor
else:
    from singlib.ddpg import load_actor

AGENT_EPOCHS = 9 * 50
"""Agent-epochs of the reproduction's agents stage (9 agents, 50 epochs)."""
SCENES = 200
"""Validation scenes of the reproduction."""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--copies", type=int, default=15)
    parser.add_argument("--baseline", help="a git ref whose singlib to time beside this one (e.g. main)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating fresh processes per side (--baseline)")
    args = parser.parse_args()
    if args.baseline:
        compare_with(args.baseline, args.scenes, args.repeats, args.rounds)
        return
    torch.set_num_threads(1)
    actor_input = ActorInput(shipped_model("autoencoder"))
    actors = [load_actor(shipped_model(policy)).actor for policy in LEARNED_POLICIES]
    agents = [type("Agent", (), {"actor": actor})() for actor in actors]       # what validate reads: .actor
    uncached = Validator(actor_input, args.scenes, cache=False)
    cached = Validator(actor_input, args.scenes)
    start = time.process_time()
    cached.first_inputs()
    fill = time.process_time() - start
    best = {"uncached": math.inf, "cached": math.inf}
    scores = {"uncached": [], "cached": []}
    for _ in range(args.repeats):
        for name, validator in (("uncached", uncached), ("cached", cached)):
            start = time.process_time()
            scores[name] = [validator(agent, 1) for agent in agents]
            best[name] = min(best[name], (time.process_time() - start) / len(agents))
    print(f"torch {torch.__version__}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, {args.scenes} validation "
          f"scenes, the {len(agents)} shipped actors, best of {args.repeats} (CPU seconds, variants interleaved)")
    for name, seconds in best.items():
        project = seconds * SCENES / args.scenes * AGENT_EPOCHS / 60
        print(f"{name:9s}: {seconds:6.3f} s an agent-epoch ({seconds / args.scenes * 1000:5.1f} ms a scene) -> "
              f"{SCENES} scenes x {AGENT_EPOCHS} agent-epochs: {project:5.1f} min of one core, {project / 2:5.1f} on 2")
    print(f"ratio cached / uncached: {best['cached'] / best['uncached']:.3f}; filling the cache once: {fill:.2f} s "
          f"({fill / args.scenes * 1000:.1f} ms a scene)")
    print(f"scores uncached {scores['uncached']}, cached {scores['cached']}: "
          f"{'the same' if scores['uncached'] == scores['cached'] else 'DIFFERENT'}")
    anatomy(actor_input, actors[-1], cached, args.copies)
    reset_cost(args.scenes, args.repeats)


def reset_cost(scenes: int, repeats: int) -> None:
    """CPU ms of one reset of a validation scene: drawn and settled (a plain env) and replayed (an env that
    remembers its scenes, after one pass that records them), interleaved, best of ``repeats``."""
    seeds = scene_seeds("validation", scenes)
    plain, remembering = SingulationEnv(), SingulationEnv()
    remembering.remember_scenes()
    for scene_seed in seeds:
        remembering.reset(seed=scene_seed)
    best = {"drawn": math.inf, "replayed": math.inf}
    for _ in range(repeats):
        for name, env in (("drawn", plain), ("replayed", remembering)):
            start = time.process_time()
            for scene_seed in seeds:
                env.reset(seed=scene_seed)
            best[name] = min(best[name], (time.process_time() - start) / len(seeds) * 1000)
    print(f"a reset: drawn {best['drawn']:.1f} ms, replayed {best['replayed']:.1f} ms "
          f"({best['replayed'] / best['drawn']:.2f})")


def validation_cost(scenes: int, repeats: int) -> dict:
    """Cached validation of the three shipped actors on ``scenes`` scenes, as training runs it: CPU seconds an
    agent-epoch (best of ``repeats``), their scores, and an episode's reset, act and step (ms, the rl-les actor)."""
    torch.set_num_threads(1)
    actor_input = ActorInput(shipped_model("autoencoder"))
    actors = [load_actor(shipped_model(policy)).actor for policy in LEARNED_POLICIES]
    agents = [type("Agent", (), {"actor": actor})() for actor in actors]       # what validate reads: .actor
    validator = Validator(actor_input, scenes)
    validator.first_inputs()
    best = math.inf
    for _ in range(repeats):
        start = time.process_time()
        scores = [validator(agent, 1) for agent in agents]
        best = min(best, (time.process_time() - start) / len(agents))
    return {"seconds": best, "scores": scores, "episode_ms": episode_anatomy(actor_input, actors[-1], validator)}


def episode_anatomy(actor_input, actor, validator: Validator) -> dict:
    """Mean ms an episode of the reset, the policy's acts and the env's steps, and pushes an episode."""
    policy = LearnedPolicy(actor, actor_input)
    env = SingulationEnv()
    seeds = scene_seeds("validation", len(validator.seeds))
    times, pushes = {"reset": 0.0, "act": 0.0, "step": 0.0}, 0
    for scene_seed in seeds:
        start = time.process_time()
        _, info = env.reset(seed=scene_seed)
        times["reset"] += time.process_time() - start
        done = False
        while not done:
            start = time.process_time()
            action = np.asarray(policy.act(info["visual_state"], info), np.float32)
            times["act"] += time.process_time() - start
            start = time.process_time()
            _, _, terminated, truncated, info = env.step(action)
            times["step"] += time.process_time() - start
            pushes += 1
            done = terminated or truncated
    return {**{k: v / len(seeds) * 1000 for k, v in times.items()}, "pushes": pushes / len(seeds)}


def compare_with(baseline: str, scenes: int, repeats: int, rounds: int) -> None:
    """``validation_cost`` of the baseline's singlib and of this tree's, alternating fresh processes."""
    here = Path(__file__).resolve().parents[1]

    def measure(root: Path) -> dict:
        benchmarks = str(Path(__file__).parent)
        code = (f"import json, sys; sys.path.insert(0, {str(root)!r}); sys.path.insert(1, {benchmarks!r}); "
                "from bench_validation import validation_cost; "
                f"print(json.dumps(validation_cost({scenes}, {repeats})))")
        env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
        return json.loads(done.stdout.strip().splitlines()[-1])

    with tempfile.TemporaryDirectory() as folder:
        archive = subprocess.run(["git", "-C", str(here), "archive", baseline, "singlib"], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
        runs = {f"baseline {baseline}": [], "this tree": []}
        for _ in range(rounds):
            runs[f"baseline {baseline}"].append(measure(Path(folder)))
            runs["this tree"].append(measure(here))
    names = list(runs)
    seconds = {name: float(np.median([r["seconds"] for r in runs[name]])) for name in names}
    print(f"validation of the {len(LEARNED_POLICIES)} shipped actors on {scenes} scenes (cached, as training runs "
          f"it), CPU seconds, best of {repeats} a process, medians of {rounds} alternating processes a side")
    for name in names:
        episode = {k: float(np.median([r["episode_ms"][k] for r in runs[name]])) for k in runs[name][0]["episode_ms"]}
        project = seconds[name] * SCENES / scenes * AGENT_EPOCHS / 60
        print(f"{name:16s}: {seconds[name]:6.3f} s an agent-epoch ({seconds[name] / scenes * 1000:5.1f} ms a scene; "
              f"{SCENES} scenes x {AGENT_EPOCHS} agent-epochs: {project / 2:5.1f} min on 2 cores); an episode: reset "
              f"{episode['reset']:.1f}, act {episode['act']:.1f}, step {episode['step']:.1f} ms "
              f"({episode['pushes']:.2f} pushes)")
    print(f"ratio this tree / baseline: {seconds[names[1]] / seconds[names[0]]:.3f}")
    scores = [r["scores"] for name in names for r in runs[name]]
    print(f"scores {scores[0]} on both sides in every round: {'yes' if all(s == scores[0] for s in scores) else 'NO'}")


def anatomy(actor_input, actor, validator: Validator, copies: int):
    episode = episode_anatomy(actor_input, actor, validator)
    print(f"an episode: {episode['reset'] + episode['act'] + episode['step']:.1f} ms, of which reset "
          f"{episode['reset']:.1f}, act {episode['act']:.1f}, step {episode['step']:.1f} "
          f"({episode['pushes']:.2f} pushes an episode)")
    policy = LearnedPolicy(actor, actor_input)
    env = SingulationEnv()
    seeds = scene_seeds("validation", len(validator.seeds))
    same = 0
    for scene_seed in seeds[:copies]:
        reference = run_episode(env, policy, scene_seed, record_heuristics=False)
        env.reset(seed=scene_seed)
        twin = copy.deepcopy(env)                     # the settled scene, copied instead of reset again
        info, actions, done = twin._info(), [], False
        while not done:
            action = np.asarray(policy.act(info["visual_state"], info), np.float32)
            _, _, terminated, truncated, info = twin.step(action)
            actions.append(action.tolist())
            done = terminated or truncated
        same += actions == reference["actions"] and info["terminal"] == reference["terminal"]
    print(f"episodes from a deep copy of the reset env that repeat the episode from a reset: {same} of "
          f"{min(copies, len(seeds))}")
    first = validator.first_inputs()
    one_by_one = np.stack([actor.act(row) for row in first])
    print(f"first actions, one batched forward vs one row at a time: largest difference "
          f"{np.abs(actor.act(first) - one_by_one).max():.1e}")


if __name__ == "__main__":
    main()
