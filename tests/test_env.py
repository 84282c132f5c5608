"""The Gymnasium API, determinism, info contents and bad input."""

import hashlib
import math
import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import singlib
from singlib import SingulationConfig
from singlib.env import MAP_KEYS, OBSERVATION_MODES, SingulationEnv
from singlib.rewards import REWARD_SCHEMES
from singlib.render import interactive_backend


@pytest.fixture
def no_window_not_said_yet(monkeypatch):
    """A process that has not yet said that render_mode="human" opens no window (it says so once a process)."""
    monkeypatch.setattr(singlib.env, "_NO_WINDOW_SAID", False)


def test_registered_and_passes_gymnasium_check_env_without_a_warning(no_window_not_said_yet):
    env = gym.make(singlib.ENV_ID)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)     # makes the env in every render mode
        check_env(env.unwrapped, skip_render_check=False)     # again: the note about the window is not repeated
        for mode in OBSERVATION_MODES:
            check_env(SingulationEnv(observation=mode), skip_render_check=True)
    messages = [str(w.message) for w in caught]
    if interactive_backend() is None:   # no display here: the one warning of render_mode="human", once a process
        assert len(messages) == 1 and "render_mode='human' opens no window" in messages[0], messages
    else:
        assert messages == []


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


def _run_digest(env, seeds, actions=ACTIONS) -> str:
    """A digest of every observation, info, reward and the env's random state of an episode per seed."""
    h = hashlib.sha256()
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        h.update(repr(env.np_random.bit_generator.state).encode())
        for action in actions:
            h.update(obs["visual_state"].tobytes() + obs["edge_distances"].tobytes())
            h.update(repr(sorted((k, v.tobytes() if isinstance(v, np.ndarray) else repr(v))
                                 for k, v in info.items())).encode())
            obs, reward, terminated, truncated, info = env.step(np.array(action, np.float32))
            h.update(np.float64(reward).tobytes())
            if terminated or truncated:
                break
        h.update(repr(env.reset()[1]["boxes"]).encode())      # a reset without a seed: the stream goes on alike
    return h.hexdigest()


@pytest.mark.parametrize("reward", ["sparse", "les"])
def test_an_env_that_remembers_its_scenes_gives_every_episode_bit_for_bit(reward):
    seeds = [3, 7, 11, 3, 19, 7]                           # seen again in the same pass, and again below
    plain = _run_digest(SingulationEnv(reward=reward), seeds)
    remembering = SingulationEnv(reward=reward)
    remembering.remember_scenes()
    assert _run_digest(remembering, seeds) == plain        # recording (and replaying the repeats)
    assert _run_digest(remembering, seeds) == plain        # replaying every scene
    # Four seeds, and the states the unseeded reset after each of them starts from (a repeated seed, the same).
    assert len(remembering._scene_memory[1]) == 4 + 4


def test_a_remembered_first_observation_cannot_be_changed_through_what_reset_returned():
    env = SingulationEnv()
    env.remember_scenes()
    obs, info = env.reset(seed=4)
    expected = info["visual_state"].copy()
    obs["visual_state"][:] = 0
    info["visual_state"][:] = 7
    assert np.array_equal(env.reset(seed=4)[1]["visual_state"], expected)


def test_the_scene_memory_forgets_when_the_config_changes_and_is_not_pickled():
    env = SingulationEnv()
    env.remember_scenes()
    env.reset(seed=2)
    env.config = SingulationConfig(n_obstacles_range=(3, 4))
    _, info = env.reset(seed=2)
    _, fresh = SingulationEnv(SingulationConfig(n_obstacles_range=(3, 4))).reset(seed=2)
    assert info["boxes"] == fresh["boxes"]
    copied = pickle.loads(pickle.dumps(env))
    assert copied._scene_memory is None
    assert copied.step(np.array([0.5, -0.5], np.float32))[4]["boxes"] == \
        env.step(np.array([0.5, -0.5], np.float32))[4]["boxes"]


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
        SingulationEnv(render_mode="window")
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


def test_render_before_reset_is_a_one_line_error():
    for mode in ("rgb_array", "rgb_array_list"):
        with pytest.raises(RuntimeError, match=r"^call reset\(\) before render\(\)$"):
            SingulationEnv(render_mode=mode).render()


def test_rgb_array_list_gives_the_motion_of_each_push_at_the_true_frame_rate():
    from singlib.sim import FRAME_RATE

    env = SingulationEnv(render_mode="rgb_array_list", render_size=96, record_frames=True)
    assert env.metadata["render_fps"] == FRAME_RATE == 24
    assert SingulationEnv(render_mode="rgb_array").metadata["render_fps"] == 2, "one still a push"
    _, info = env.reset(seed=4)     # three pushes below leave it unsingulated
    start = env.render()
    assert len(start) == 1 and start[0].shape == (96, 96, 3) and start[0].dtype == np.uint8
    _, _, _, _, info = env.step([0.25, 0.0])
    motion = env.render()
    # One image per recorded frame: the stroke and the settling, 1/24 simulated second apart.
    assert len(motion) == len(info["frames"]) > 5
    times = np.array([f.time for f in info["frames"]])
    assert np.allclose(np.diff(times)[:-1], 1 / FRAME_RATE, atol=1e-9)
    assert not np.array_equal(motion[0], motion[-1]), "the boxes move"
    assert env.render() == [], "render() returns what came since the last call"
    env.step([-0.5, 0.0])
    env.step([0.5, 0.0])
    assert len(env.render()) > 2, "two pushes' frames, gathered until render() is called"
    env.reset(seed=4)
    again = env.render()
    assert len(again) == 1 and np.array_equal(again[0], start[0])


def test_the_made_env_renders_the_motion_too_and_needs_a_reset():
    env = gym.make(singlib.ENV_ID, render_mode="rgb_array_list", render_size=64)
    assert env.render_mode == "rgb_array_list", "native: gym.make adds no RenderCollection"
    with pytest.raises(gym.error.ResetNeeded):
        env.render()
    env.reset(seed=1)
    env.step([0.0, 0.0])
    assert len(env.render()) > 2


def test_human_mode_plays_the_motion_in_a_matplotlib_window(monkeypatch):
    import matplotlib.pyplot as plt

    import singlib.render

    shown = []
    monkeypatch.setattr(singlib.env, "interactive_backend", lambda: "TkAgg")
    monkeypatch.setattr(singlib.render, "interactive_backend", lambda: "TkAgg")
    monkeypatch.setattr(plt, "pause", lambda seconds: shown.append(seconds))
    env = SingulationEnv(render_mode="human", render_size=64, record_frames=True)
    env.reset(seed=3)
    assert len(shown) == 1
    _, _, _, _, info = env.step([0.25, 0.0])
    assert len(shown) == 1 + len(info["frames"]) and shown[-1] == pytest.approx(1 / 24)
    assert env.render() is None and len(shown) == 2 + len(info["frames"])
    env.close()


def test_human_mode_without_a_display_warns_once_in_one_line_and_still_runs(no_window_not_said_yet):
    if interactive_backend() is not None:
        pytest.skip("this machine has a display")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = SingulationEnv(render_mode="human")
        assert caught == [], "making a human-mode env says nothing: only showing something does"
        env.reset(seed=0)
        env.step([0.0, 0.0])
        assert env.render() is None
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    assert "opens no window" in str(caught[0].message) and "rgb_array" in str(caught[0].message)


def test_info_maps_false_leaves_only_the_heavy_maps_out():
    actions = [(0.3, -0.2), (-0.7, 0.9)]
    light, full = SingulationEnv(info_maps=False), SingulationEnv()
    results = []
    for env in (light, full):
        obs, info = env.reset(seed=6)
        infos, observations = [info], [obs]
        for a in actions:
            obs, *_, info = env.step(a)
            infos.append(info)
            observations.append(obs)
        results.append((infos, observations))
    for light_info, full_info in zip(results[0][0], results[1][0], strict=True):
        assert set(full_info) - set(light_info) == set(MAP_KEYS)
        for key in light_info:
            assert pickle.dumps(light_info[key]) == pickle.dumps(full_info[key]), key
        assert len(pickle.dumps(light_info)) < 5_000 < 100_000 < len(pickle.dumps(full_info))
    for a, b in zip(results[0][1], results[1][1], strict=True):
        np.testing.assert_array_equal(a["visual_state"], b["visual_state"])
    np.testing.assert_array_equal(light.state_views()["heightmap"], full.state_views()["heightmap"])


# --- pickling --------------------------------------------------------------------------------------------------
def _continue(env, actions):
    """Push on from where env is; then start the next scene from the env's own stream (no seed)."""
    out = []
    for a in actions:
        if env.terminal is not None:
            break
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((pickle.dumps(obs), reward, terminated, truncated, info["terminal"], info["full_state"].tobytes(),
                    info["sim_steps"]))
    obs, info = env.reset()
    out.append((pickle.dumps(obs), info["full_state"].tobytes()))
    return out


@pytest.mark.parametrize("observation", OBSERVATION_MODES)
@pytest.mark.parametrize("reward", REWARD_SCHEMES)
def test_the_env_pickles_with_the_stdlib_and_continues_identically(observation, reward):
    rng = np.random.default_rng(11)
    actions = rng.uniform(-1, 1, (6, 2))
    fresh = SingulationEnv(reward=reward, observation=observation, render_size=64)
    copy = pickle.loads(pickle.dumps(fresh))
    assert copy.sim is None and copy.observation_space == fresh.observation_space
    for pushes_before in (0, 2):          # just after a reset, and mid-episode
        env = SingulationEnv(reward=reward, observation=observation)
        env.reset(seed=5)
        for a in actions[:pushes_before]:
            env.step(a)
        copy = pickle.loads(pickle.dumps(env))
        assert (copy.pushes, copy.terminal) == (env.pushes, env.terminal)
        assert _continue(copy, actions[pushes_before:]) == _continue(env, actions[pushes_before:])


def test_a_pickled_env_continues_identically_in_another_process_and_through_gym_make(tmp_path):
    env = gym.make(singlib.ENV_ID, reward="les", render_mode="rgb_array_list", render_size=48, record_frames=True)
    env.reset(seed=10)               # four pushes below leave it unsingulated
    env.step([0.1, 0.3])
    env.render()
    env.step([0.6, -0.2])
    pending = env.render()
    env.step([0.6, -0.2])
    (tmp_path / "env.pkl").write_bytes(pickle.dumps(env))
    copy = pickle.loads((tmp_path / "env.pkl").read_bytes())
    assert [f.tobytes() for f in copy.render()] == [f.tobytes() for f in env.render()], "unrendered frames kept"
    assert len(pending) > 2
    code = ("import pickle, sys; env = pickle.load(open(sys.argv[1], 'rb')); "
            "obs, r, te, tr, info = env.step([-0.4, 0.5]); print(r, te, tr, info['full_state'].tobytes().hex())")
    there = subprocess.run([sys.executable, "-c", code, str(tmp_path / "env.pkl")], capture_output=True, text=True,
                           check=True).stdout.split()
    _, r, te, tr, info = env.step([-0.4, 0.5])
    assert there == [str(r), str(te), str(tr), info["full_state"].tobytes().hex()]


def test_an_explicit_scene_and_a_finished_episode_pickle_too():
    scene = [{"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.015, 0.015, 0.01)},
             {"x": -0.045, "y": 0.0, "yaw": 0.0, "half_extents": (0.01, 0.01, 0.005)}]
    env = SingulationEnv()
    env.reset(options={"objects": scene})
    scene[0]["x"] = 0.1      # the env keeps its own copy of the objects
    copy = pickle.loads(pickle.dumps(env))
    assert copy.state_views()["full_state"].tobytes() == env.state_views()["full_state"].tobytes()
    env.step([0.0, 0.0])
    assert env.terminal == "singulated"
    copy = pickle.loads(pickle.dumps(env))
    assert copy.terminal == "singulated"
    with pytest.raises(RuntimeError, match="has ended"):
        copy.step([0.0, 0.0])


def _push_in_a_worker(env, action):
    """Runs in a spawn worker: the env arrived pickled."""
    _, reward, _, _, info = env.step(action)
    return reward, info["full_state"].tobytes()


def test_a_spawn_pool_takes_the_env():
    import multiprocessing

    env = SingulationEnv(reward="es")
    env.reset(seed=3)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        there = pool.apply(_push_in_a_worker, (env, [0.2, 0.2]))
    assert there == _push_in_a_worker(env, [0.2, 0.2])


GYMNASIUM_HAS_PLUGINS = int(gym.__version__.split(".")[0]) < 1
"""Gymnasium 0.29 imports every "gymnasium.envs" entry point on `import gymnasium`; 1.x has no plugins."""


def test_import_singlib_is_light_so_the_plugin_costs_import_gymnasium_little():
    code = ("import sys, singlib; heavy = [m for m in ('singlib.env', 'scipy', 'pymunk', 'torch') if m in sys.modules];"
            " print(heavy, len(singlib.ENVIRONMENTS))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["[]", "3"]


def test_the_lazy_names_of_the_package_are_its_modules_and_classes():
    assert singlib.SingulationEnv is SingulationEnv
    assert singlib.heuristics.__name__ == "singlib.heuristics"
    assert {"SingulationEnv", "Box", "heuristics", "env"} <= set(dir(singlib))
    with pytest.raises(AttributeError, match="no attribute 'not_a_module'"):
        _ = singlib.not_a_module


def test_every_id_is_registered_with_the_time_limit_of_the_config():
    for env_id in singlib.ENVIRONMENTS:
        assert gym.spec(env_id).max_episode_steps == SingulationConfig().max_steps


def test_a_bare_id_needs_no_import_singlib_on_gymnasium_0_29_and_the_prefix_on_1_x():
    code = "import gymnasium as gym; env = gym.make('singlib/Singulation-v0'); print(env.spec.max_episode_steps)"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    if GYMNASIUM_HAS_PLUGINS:
        from importlib import metadata
        plugins = [p.value for p in metadata.entry_points(group="gymnasium.envs") if p.name == "singlib"]
        if not plugins:
            pytest.skip("singlib runs from a checkout without its install metadata (pip install -e . declares it)")
        assert plugins == ["singlib.registration:register_envs"]
        assert run.returncode == 0, run.stderr[-2000:]
        assert run.stdout.strip() == str(SingulationConfig().max_steps)
    else:
        assert run.returncode != 0 and "NamespaceNotFound" in run.stderr, run.stderr[-2000:]
