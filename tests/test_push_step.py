"""The push step gives the same scenes and episodes, bit for bit, as the committed code did before its overhead
was cut (``benchmarks/bench_push_step.py``): digests of random episodes, recorded once, compared here."""

import hashlib

import numpy as np
import pytest

from singlib.env import SingulationEnv

VIEWS = ("heightmap", "target_mask", "visual_state", "full_state", "edge_distances")


def episodes_digest(first_seed: int, episodes: int, reward: str = "sparse") -> str:
    """sha256 of every view, reward, ending, physics step count and push plan of random-action episodes."""
    env = SingulationEnv(reward=reward)
    rng = np.random.default_rng(first_seed)
    digest = hashlib.sha256()
    for seed in range(first_seed, first_seed + episodes):
        _, info = env.reset(seed=seed)
        digest.update(b"".join(np.ascontiguousarray(info[k]).tobytes() for k in VIEWS))
        done = False
        while not done:
            _, reward_value, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
            digest.update(b"".join(np.ascontiguousarray(info[k]).tobytes() for k in VIEWS))
            push = info["push"]
            digest.update(np.array([reward_value, info["sim_steps"], info["settled"], push["theta"],
                                    push["distance"], *push["p1"], *push["p2"], push["offset"]]).tobytes())
            digest.update(str(info["terminal"]).encode())
            done = terminated or truncated
    return digest.hexdigest()


RECORDED = {
    (0, 25, "sparse"): "a46f8c13317730dfe05c0ddbb8506202d0f13fc12f32ee6ed5a2f6dc8ce4d68b",
    (1000, 15, "es"): "c21badc7df5ca643a41e5033727dfebe5eedfe30024a93c3013d3a64b2ced48c",
    (2000, 20, "les"): "b8c9f967dba3e147dfaa0f7647c67c81231a04fe4ac7f5483fa57386ca974ec7",
}
"""Digests recorded with the push step as it was before its overhead was cut (commit 6886d6e; the LES one at
8620f6b, before the second cut and the heuristics' kept map)."""


@pytest.mark.parametrize("first_seed, episodes, reward", list(RECORDED))
def test_episodes_are_bit_identical_to_the_recorded_ones(first_seed, episodes, reward):
    assert episodes_digest(first_seed, episodes, reward) == RECORDED[(first_seed, episodes, reward)]
