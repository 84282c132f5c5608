"""The three reward schemes: the shaping rewards the heuristic's direction, terminals are shared."""

import math

import numpy as np
import pytest

from singlib import SingulationConfig
from singlib.actions import push_to_action
from singlib.env import SingulationEnv
from singlib.heuristics import es_decision, les_decision
from singlib.rewards import angle_error, reward_function, shaped_reward, sparse_reward

CFG = SingulationConfig()


def test_angle_error_values():
    assert angle_error(0.0, 0.0) == pytest.approx(0.0)
    assert angle_error(0.0, math.pi) == pytest.approx(1.0)
    assert angle_error(0.3, 0.3 + math.pi / 2) == pytest.approx(0.5)
    assert angle_error(-3.0, 3.0) == pytest.approx(angle_error(0.0, 2 * math.pi - 6.0))  # wraps through the cosine


@pytest.fixture(scope="module")
def cluttered_state():
    env = SingulationEnv()
    _, info = env.reset(seed=4)
    return info["visual_state"]


@pytest.mark.parametrize("scheme, decide", [("es", es_decision), ("les", les_decision)])
def test_push_along_the_heuristic_earns_more_than_opposite(cluttered_state, scheme, decide):
    reward = reward_function(scheme, CFG)
    theta_h = decide(cluttered_state, CFG).theta
    along = reward(cluttered_state, push_to_action(theta_h, 0.05, CFG), None)
    side = reward(cluttered_state, push_to_action(theta_h + math.pi / 2, 0.05, CFG), None)
    opposite = reward(cluttered_state, push_to_action(theta_h + math.pi, 0.05, CFG), None)
    assert along == pytest.approx(-1 / 30, abs=1e-6)
    assert side == pytest.approx(-1.5 / 30, abs=1e-6)
    assert opposite == pytest.approx(-2 / 30, abs=1e-6)
    assert along > side > opposite


def test_terminal_rewards_are_identical_across_schemes(cluttered_state):
    action = np.array([0.2, 0.0])
    for terminal, expected in (("singulated", 1.0), ("fell", -1.0)):
        values = {s: reward_function(s, CFG)(cluttered_state, action, terminal) for s in ("sparse", "es", "les")}
        assert set(values.values()) == {expected}


def test_invalid_and_max_steps_get_the_ordinary_step_reward(cluttered_state):
    action = np.array([0.2, 0.0])
    for terminal in (None, "invalid", "max_steps"):
        assert reward_function("sparse", CFG)(cluttered_state, action, terminal) == pytest.approx(-1 / 15)
        shaped = reward_function("es", CFG)(cluttered_state, action, terminal)
        assert -1 / 15 <= shaped <= -1 / 30
        assert shaped == pytest.approx(reward_function("es", CFG)(cluttered_state, action, None))


def test_relabelling_from_stored_angles_equals_the_reward_function(cluttered_state):
    theta_h = es_decision(cluttered_state, CFG).theta
    for a0 in np.linspace(-1, 1, 9):
        action = np.array([a0, 0.3])
        direct = reward_function("es", CFG)(cluttered_state, action, None)
        assert shaped_reward(math.pi * a0, theta_h, None, CFG.max_steps) == pytest.approx(direct)
    assert sparse_reward("singulated", 15) == shaped_reward(0.0, 2.0, "singulated", 15) == 1.0


@pytest.mark.parametrize("scheme", ["es", "les"])
def test_the_env_pays_the_shaped_reward_of_the_state_before_the_push(scheme):
    env = SingulationEnv(reward=scheme)
    _, info = env.reset(seed=9)
    rng = np.random.default_rng(0)
    for _ in range(4):
        before = info["visual_state"]
        action = rng.uniform(-1, 1, 2)
        _, reward, terminated, truncated, info = env.step(action)
        assert reward == pytest.approx(reward_function(scheme, CFG)(before, action, info["terminal"]))
        if terminated or truncated:
            break
