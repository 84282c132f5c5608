"""Episodes: the fixed scene sets and one episode of a policy, recorded.

* **Scenes.** ``scene_seeds("evaluation", n, seed)`` are the evaluation
  scenes: n episode seeds drawn from ``seed``, all in [0, 2^31). Validation
  scenes (for model selection) come from the same seed but lie in
  [2^31, 2^32), so the two sets can never share a scene.
* **Episodes.** An episode is fully determined by its scene seed and the
  policy (a random policy is reseeded from the scene seed).
* **Records.** Every episode keeps its scene seed, pushes, ending, the actions
  taken, and the ES and LES actions on every state it visited (for the
  decision-similarity analysis).
* **Motion.** ``episode_frames`` keeps an episode as the frames an env with
  ``record_frames=True`` records, for ``singlib.render``'s animations.

This sits below learning and the paper's evaluation: training validates its
agents with ``run_episode`` and the evaluation harness runs it on many scenes.
"""

from __future__ import annotations

import time

import numpy as np

from .config import REPRODUCTION
from .env import SingulationEnv
from .heuristics import decide_both
from .sim import Frame

SCENE_SET_OFFSETS = {"evaluation": 0, "validation": 2 ** 31}
DEFAULT_EVALUATION_SEED = REPRODUCTION.evaluation_seed
"""The released code evaluates on seed + 1 = 1 by default (``ReproductionConfig.evaluation_seed``)."""


def scene_seeds(kind: str = "evaluation", n: int = 200, seed: int = DEFAULT_EVALUATION_SEED) -> list[int]:
    """n episode seeds of a scene set ('evaluation' in [0, 2^31), 'validation' in [2^31, 2^32))."""
    if kind not in SCENE_SET_OFFSETS:
        raise ValueError(f"scene set must be one of {sorted(SCENE_SET_OFFSETS)}, got {kind!r}")
    if n < 0:
        raise ValueError(f"the number of scenes must be >= 0, got {n}")
    rng = np.random.default_rng([seed, 0 if kind == "evaluation" else 1])
    return [int(s) + SCENE_SET_OFFSETS[kind] for s in rng.integers(0, 2 ** 31, n)]


def run_episode(env: SingulationEnv, policy, scene_seed: int, record_heuristics: bool = True) -> dict:
    """Run one episode of ``policy`` from scene ``scene_seed``; returns its record.

    The record: scene_seed, pushes, terminal, actions (list of [a0, a1]),
    rewards, and, with record_heuristics, es_actions and les_actions on every
    state the policy visited (the state before each push).
    """
    policy.reset(scene_seed)
    _, info = env.reset(seed=scene_seed)
    actions, rewards, es, les = [], [], [], []
    done = False
    while not done:
        v = info["visual_state"]
        if record_heuristics:
            es_decision, les_decision = decide_both(v, env.config)
            es.append(es_decision.action.tolist())
            les.append(les_decision.action.tolist())
        action = np.asarray(policy.act(v, info), dtype=np.float32)
        _, reward, terminated, truncated, info = env.step(action)
        actions.append(action.tolist())
        rewards.append(reward)
        done = terminated or truncated
    record = {"scene_seed": scene_seed, "pushes": info["pushes"], "terminal": info["terminal"],
              "actions": actions, "rewards": rewards}
    if record_heuristics:
        record.update(es_actions=es, les_actions=les)
    return record


def episode_frames(env: SingulationEnv, policy, scene_seed: int) -> tuple[list[Frame], list[str]]:
    """Run one episode of ``policy`` on ``env`` (made with ``record_frames=True``) and keep every frame.

    policy: anything with ``reset(seed)`` and ``act(visual_state, info)``. Returns the frames (the start
    state, then each push's stroke and settling, 24 a simulated second) and a caption for each
    ("push 2", "push 3: singulated").
    """
    if not env.unwrapped.record_frames:
        raise ValueError("episode_frames needs an env made with record_frames=True")
    policy.reset(scene_seed)
    _, info = env.reset(seed=scene_seed)
    frames, captions = list(info["frames"]), [f"seed {scene_seed}: start"]
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(policy.act(info["visual_state"], info))
        done = terminated or truncated
        pushed = info["frames"][1:]               # the first frame repeats the end of the previous push
        frames += pushed
        label = f"push {info['pushes']}"
        captions += [label] * (len(pushed) - 1) + [label + (f": {info['terminal']}" if done else "")]
    return frames, captions


def success_rate(env, act, seeds) -> float:
    """Share of the scenes ``seeds`` that ``act(observation) -> action`` singulates, one episode each, in any env
    of singlib's (made with ``gym.make`` or wrapped: observations as that env gives them)."""
    wins = 0
    for seed in seeds:
        observation, info = env.reset(seed=seed)
        done = False
        while not done:
            observation, _, terminated, truncated, info = env.step(act(observation))
            done = terminated or truncated
        wins += info["terminal"] == "singulated"
    return wins / len(seeds)


def pushes_per_second(env, pushes: int, rng: np.random.Generator) -> float:
    """Speed of an env alone (physics, rendering V and whatever its wrappers add) under uniformly random pushes."""
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(pushes):
        _, _, terminated, truncated, _ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        if terminated or truncated:
            env.reset()
    return pushes / (time.perf_counter() - start)
