"""The Gymnasium API, determinism, info contents and bad input."""

import hashlib
import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import singlib
from singlib import SingulationConfig
from singlib.env import OBSERVATION_MODES, SingulationEnv


def test_registered_and_passes_gymnasium_check_env_without_a_warning():
    env = gym.make(singlib.ENV_ID)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
        for mode in OBSERVATION_MODES:
            check_env(SingulationEnv(observation=mode), skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_the_registered_spec_tells_the_episode_length():
    assert gym.spec(singlib.ENV_ID).max_episode_steps == SingulationConfig().max_steps
    assert gym.make(singlib.ENV_ID).spec.max_episode_steps == 15


def _tuples(env, seed: int, actions):
    obs, info = env.reset(seed=seed)
    out = [(obs["visual_state"].tobytes(), info["full_state"].tobytes())]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs["visual_state"].tobytes(), reward, terminated, truncated, info["terminal"]))
        if terminated or truncated:
            break
    return out


def test_the_made_env_and_the_raw_env_answer_alike_and_truncate_once():
    rng = np.random.default_rng(4)
    actions = rng.uniform(-1, 1, (15, 2))
    made = gym.make(singlib.ENV_ID, disable_env_checker=True)
    for seed in range(4):
        assert _tuples(made, seed, actions) == _tuples(SingulationEnv(), seed, actions)
    # A push that singulates on the last allowed push: terminated, and truncated as Gymnasium's TimeLimit says.
    config = SingulationConfig(max_steps=1)
    scene = [{"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.015, 0.015, 0.01)},
             {"x": -0.045, "y": 0.0, "yaw": 0.0, "half_extents": (0.01, 0.01, 0.005)}]
    answers = []
    for env in (SingulationEnv(config), gym.make(singlib.ENV_ID, config=config, max_episode_steps=config.max_steps,
                                                 disable_env_checker=True)):
        env.reset(options={"objects": scene})
        _, reward, terminated, truncated, info = env.step([0.0, 0.0])
        answers.append((reward, terminated, truncated, info["terminal"]))
    assert answers[0] == answers[1] == (1.0, True, True, "singulated")


def test_observation_modes():
    n = SingulationConfig().image_size
    shapes = {"image": {"visual_state": ((1, n, n), np.uint8), "edge_distances": ((4,), np.float32)},
              "float": {"visual_state": ((n, n), np.float32), "edge_distances": ((4,), np.float32)},
              "privileged": {"visual_state": ((n, n), np.float32), "edge_distances": ((4,), np.float32),
                             "full_state": ((144,), np.float32)}}
    for mode, expected in shapes.items():
        env = SingulationEnv(observation=mode)
        obs, info = env.reset(seed=5)
        assert {k: (v.shape, v.dtype) for k, v in obs.items()} == expected, mode
        assert env.observation_space.contains(obs)
        assert "full_state" in info, "the dataset and the critic read the full state from info"
    assert "full_state" not in SingulationEnv().observation_space.spaces, "privileged only when asked for"
    image, _ = SingulationEnv().reset(seed=5)
    float_v, info = SingulationEnv(observation="float").reset(seed=5)
    np.testing.assert_array_equal(float_v["visual_state"], info["visual_state"])
    np.testing.assert_allclose(image["visual_state"][0] / 255, info["visual_state"], atol=0.002)
    assert set(np.unique(image["visual_state"])) == {0, 128, 255}
    pixels, _ = SingulationEnv(observation="pixels").reset(seed=5)
    np.testing.assert_array_equal(pixels, image["visual_state"])
    with pytest.raises(ValueError, match="observation must be one of"):
        SingulationEnv(observation="latent")


def test_observations_stay_within_their_bounds_when_the_target_falls():
    env = SingulationEnv(observation="privileged")
    edge = [{"x": 0.22, "y": 0.0, "yaw": 0.0, "half_extents": (0.015, 0.015, 0.01)},
            {"x": 0.18, "y": 0.0, "yaw": 0.0, "half_extents": (0.01, 0.01, 0.005)}]
    env.reset(options={"objects": edge})
    obs, _, _, _, info = env.step([0.0, 1.0])
    assert info["terminal"] == "fell" and obs["edge_distances"][0] < 0
    assert env.observation_space.contains(obs)
    rng = np.random.default_rng(3)
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            assert env.observation_space.contains(obs)
            obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
            done = terminated or truncated
        assert env.observation_space.contains(obs)


def test_reset_returns_the_documented_info():
    env = SingulationEnv()
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert info["visual_state"].shape == (128, 128) and info["visual_state"].dtype == np.float32
    assert set(np.unique(info["visual_state"])) <= {0.0, 0.5, 1.0}
    assert info["heightmap"].dtype == np.float32 and info["heightmap"].max() <= 0.04 + 1e-6
    assert info["target_mask"].dtype == bool and info["target_mask"].any()
    assert info["full_state"].shape == (144,) and info["full_state"].dtype == np.float32
    assert info["terminal"] is None and info["pushes"] == 0
    assert 1 <= info["obstacles"] <= 13


def _episode_digest(seed: int, actions) -> str:
    env = SingulationEnv()
    obs, info = env.reset(seed=seed)
    h = hashlib.sha256(obs["visual_state"].tobytes() + info["full_state"].tobytes())
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        h.update(info["full_state"].tobytes() + np.float64(reward).tobytes())
        if terminated or truncated:
            break
    return h.hexdigest()


ACTIONS = [(0.3, -0.2), (-0.7, 0.9), (0.95, 0.1), (0.0, -1.0)]


def test_same_seed_same_scene_and_episode_in_this_process():
    assert _episode_digest(7, ACTIONS) == _episode_digest(7, ACTIONS)
    assert _episode_digest(7, ACTIONS) != _episode_digest(8, ACTIONS)


def test_same_seed_same_scene_and_episode_in_two_other_processes():
    code = ("import sys; sys.path.insert(0, {!r}); from test_env import _episode_digest, ACTIONS; "
            "print(_episode_digest(7, ACTIONS))").format(str(__import__("pathlib").Path(__file__).parent))
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
            for _ in range(2)]
    assert runs[0] == runs[1] == _episode_digest(7, ACTIONS)


def test_reset_without_seed_continues_the_stream():
    env = SingulationEnv()
    env.reset(seed=1)
    first = env.reset()[1]["full_state"]
    env.reset(seed=1)
    second = env.reset()[1]["full_state"]
    np.testing.assert_array_equal(first, second)


def test_step_reports_push_and_ends_cleanly():
    env = SingulationEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for pushes in range(1, 16):
        _obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        assert info["pushes"] == pushes
        assert set(info["push"]) >= {"p1", "p2", "theta", "distance"}
        if terminated or truncated:
            break
    assert info["terminal"] in ("singulated", "fell", "invalid", "max_steps")
    assert truncated == (info["pushes"] == 15) and (info["terminal"] == "max_steps") <= truncated
    assert reward in (1.0, -1.0, -1 / 15)
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0, 0.0])


def test_max_steps_truncates_with_the_step_reward():
    env = SingulationEnv(SingulationConfig(max_steps=1))
    env.reset(options={"objects": [
        {"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.02, 0.02, 0.01)},
        {"x": 0.2, "y": 0.0, "yaw": 0.0, "half_extents": (0.02, 0.02, 0.01)},
        {"x": 0.0, "y": 0.034, "yaw": 0.0, "half_extents": (0.02, 0.01, 0.01)},
    ]})
    _, reward, terminated, truncated, info = env.step([0.5, -1.0])  # +y toward the close neighbour
    assert info["terminal"] == "max_steps" and truncated and not terminated
    assert reward == pytest.approx(-1.0)


def test_singulated_and_fell_rewards():
    env = SingulationEnv()
    scene = [{"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.015, 0.015, 0.01)},
             {"x": -0.045, "y": 0.0, "yaw": 0.0, "half_extents": (0.01, 0.01, 0.005)}]
    env.reset(options={"objects": scene})
    _, reward, terminated, _, info = env.step([0.0, 0.0])  # away from the obstacle
    assert info["terminal"] == "singulated" and terminated and reward == 1.0
    edge = [{"x": 0.22, "y": 0.0, "yaw": 0.0, "half_extents": (0.015, 0.015, 0.01)},
            {"x": 0.18, "y": 0.0, "yaw": 0.0, "half_extents": (0.01, 0.01, 0.005)}]
    env.reset(options={"objects": edge})
    _, reward, terminated, _, info = env.step([0.0, 1.0])  # off the table
    assert info["terminal"] == "fell" and terminated and reward == -1.0


def test_obstacles_that_leave_the_table_are_removed():
    env = SingulationEnv()
    scene = [{"x": 0.17, "y": 0.0, "yaw": 0.0, "half_extents": (0.015, 0.015, 0.01)},
             {"x": 0.21, "y": 0.0, "yaw": 0.0, "half_extents": (0.02, 0.02, 0.01)},
             {"x": -0.2, "y": 0.2, "yaw": 0.0, "half_extents": (0.01, 0.01, 0.01)}]
    env.reset(options={"objects": scene})
    _, _, _, _, info = env.step([0.0, -0.4])
    assert info["obstacles"] == 1 and len(info["boxes"]) == 2
    assert info["terminal"] in (None, "singulated")


@pytest.mark.parametrize("action, message", [
    ([math.nan, 0.0], "finite"), ([0.0, math.inf], "finite"), ([0.0, 0.0, 0.0], "shape"),
    ([[0.0, 0.0]], "shape"), ([1.5, 0.0], r"\[-1, 1\]"), ([0.0, -1.01], r"\[-1, 1\]"), ("left", "two numbers"),
    (["0.1", "0.2"], "two numbers.*strings"), ([True, False], "two numbers.*booleans"), (None, "got None$"),
    ([0.1, None], "two numbers"),
])
def test_bad_actions_raise_a_clear_value_error(action, message):
    env = SingulationEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_numbers_of_any_numeric_type_are_actions():
    env = SingulationEnv()
    for action in ([0, 1], np.float32([0.25, 0.0]), (np.int64(0), -0.5), [np.float64(0.1), 0.2]):
        env.reset(seed=0)
        env.step(action)


@pytest.mark.parametrize("seed", [True, False, -1, 1.5, "7", np.bool_(True)])
def test_bad_seeds_raise_a_clear_value_error(seed):
    with pytest.raises(ValueError, match=r"^seed must be a non-negative integer or None, got"):
        SingulationEnv().reset(seed=seed)


def test_a_numpy_integer_seed_is_that_seed():
    a, b = SingulationEnv().reset(seed=np.int64(9))[1], SingulationEnv().reset(seed=9)[1]
    np.testing.assert_array_equal(a["full_state"], b["full_state"])


def test_options_must_be_a_dict():
    with pytest.raises(ValueError, match=r"^options must be a dict .* got str 'notadict'$"):
        SingulationEnv().reset(options="notadict")
    with pytest.raises(ValueError, match=r"got list"):
        SingulationEnv().reset(options=[{"x": 0}])


def test_actions_outside_by_rounding_are_accepted():
    env = SingulationEnv()
    env.reset(seed=0)
    env.step([1.0 + 1e-9, -1.0 - 1e-9])


def test_bad_constructor_arguments():
    with pytest.raises(ValueError, match="reward"):
        SingulationEnv(reward="dense")
    with pytest.raises(ValueError, match="render_mode"):
        SingulationEnv(render_mode="human")
    with pytest.raises(ValueError, match="option"):
        SingulationEnv().reset(options={"scene": []})


def test_render_rgb_array():
    env = SingulationEnv(render_mode="rgb_array", render_size=200)
    env.reset(seed=2)
    before = env.render()
    env.step([0.25, 0.0])
    after = env.render()
    assert before.shape == (200, 200, 3) and before.dtype == np.uint8
    red = (after[..., 0] > 180) & (after[..., 1] < 80)
    assert red.sum() > 20, "the target is drawn red"
    blue = (after[..., 2] > 150) & (after[..., 0] < 60)
    assert blue.sum() > 10, "the last push is drawn"
    assert SingulationEnv().render() is None
