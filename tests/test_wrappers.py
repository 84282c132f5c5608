"""The env for other libraries: the flat id, the latent-observation wrapper, Stable-Baselines3 out of the box,
videos of moving pushes."""

import json
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import load_experiment

import singlib
from singlib.env import SingulationEnv
from singlib.actor_input import ActorInput
from singlib.agents import shipped_model
from singlib.observation import codes_from_visual_state
from singlib.wrappers import LatentObservation, RecordPushVideo, SingulationLatentEnv, latent_bounds

ROOT = Path(__file__).parents[1]
NO_SB3 = "Stable-Baselines3 is not installed (pip install -e '.[sb3]')"


def test_latent_observation_is_the_training_pipelines_actor_input():
    env = LatentObservation(SingulationEnv())
    obs, info = env.reset(seed=4)
    assert obs.shape == (260,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    # training_arrays builds the actor input from the stored codes and the full state's last 4 numbers
    reference = ActorInput(shipped_model("autoencoder"))
    expected = reference(codes_from_visual_state(info["visual_state"])[None], info["full_state"][None, -4:])[0]
    np.testing.assert_array_equal(obs, expected)
    obs, *_, info = env.step([0.25, 0.0])
    assert obs.shape == (260,) and np.array_equal(obs[-4:], info["edge_distances"])


def test_latent_observation_wraps_any_observation_mode_and_only_a_singulation_env():
    a = LatentObservation(SingulationEnv(observation="pixels")).reset(seed=2)[0]
    b = LatentObservation(gym.make(singlib.ENV_ID, observation="privileged")).reset(seed=2)[0]
    c = LatentObservation(SingulationEnv(info_maps=False)).reset(seed=2)[0]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    with pytest.raises(ValueError, match="wraps a SingulationEnv"):
        LatentObservation(gym.make("CartPole-v1"))


def test_stable_baselines3_builds_a_cnn_on_the_default_observation_with_a_16k_buffer_per_state():
    sb3 = pytest.importorskip("stable_baselines3", reason=NO_SB3)
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.torch_layers import NatureCNN

    env = gym.make(singlib.ENV_ID)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == [], "no 'unconventional shape' or other warning"
    model = sb3.TD3("MultiInputPolicy", env, buffer_size=100, learning_starts=10, device="cpu")
    assert isinstance(model.actor.features_extractor.extractors["visual_state"], NatureCNN)
    images = model.replay_buffer.observations["visual_state"]
    assert images.dtype == np.uint8 and images[0].nbytes == 128 * 128
    cnn = sb3.TD3("CnnPolicy", SingulationEnv(observation="pixels"), buffer_size=100, device="cpu")
    assert isinstance(cnn.actor.features_extractor, NatureCNN)


def test_the_sb3_example_trains_and_reports_speed_and_success():
    pytest.importorskip("stable_baselines3", reason=NO_SB3)
    run = subprocess.run([sys.executable, str(ROOT / "experiments" / "sb3_latent.py"), "--steps", "300",
                          "--eval-scenes", "2"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "TD3 on the latent observation: 300 pushes in" in run.stdout and "pushes/s" in run.stdout
    assert "success on 2 evaluation scenes: trained" in run.stdout


# --- the flat id -----------------------------------------------------------------------------------------------
def test_the_flat_id_gives_the_actor_input_and_passes_both_env_checkers_without_a_warning():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(singlib.LATENT_ENV_ID)
    assert isinstance(env.unwrapped, SingulationLatentEnv)
    assert env.observation_space.shape == (260,) and env.observation_space.dtype == np.float32
    assert env.spec.max_episode_steps == 15
    wrapped = LatentObservation(SingulationEnv())
    for seed in (2, 3):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, wrapped.reset(seed=seed)[0])
        np.testing.assert_array_equal(env.step([0.3, 0.1])[0], wrapped.step([0.3, 0.1])[0])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert [str(w.message) for w in caught] == [], "finite bounds: no 'infinite bound' or other warning"
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker", reason=NO_SB3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(gym.make(singlib.LATENT_ENV_ID))
    assert [str(w.message) for w in caught] == []


def test_the_latent_bounds_hold_for_any_picture():
    env = SingulationLatentEnv()
    low, high = latent_bounds(env.actor_input)
    assert np.isfinite(low).all() and np.isfinite(high).all() and (low < high).all()
    rng = np.random.default_rng(0)
    codes = np.concatenate([rng.integers(0, 3, (6, 128, 128)), np.zeros((1, 128, 128)), np.full((1, 128, 128), 2)])
    latents = env.actor_input(codes.astype(np.uint8), np.zeros((len(codes), 4)))[:, :256]
    assert ((latents >= low) & (latents <= high)).all()


def test_the_flat_id_pickles_and_continues_identically():
    env = gym.make(singlib.LATENT_ENV_ID, reward="es")
    env.reset(seed=4)
    env.step([0.2, -0.3])
    copy = pickle.loads(pickle.dumps(env))
    for a in ([0.7, 0.0], [-0.1, 0.9]):
        mine, theirs = env.step(a), copy.step(a)
        np.testing.assert_array_equal(mine[0], theirs[0])
        assert mine[1:4] == theirs[1:4]


def test_the_module_colon_id_form_makes_the_flat_env_without_importing_singlib_first():
    # Gymnasium 0.29 imports singlib itself, from its plugin entry point (tests/test_env.py).
    first = "" if int(gym.__version__.split(".")[0]) < 1 else "assert 'singlib' not in sys.modules; "
    code = ("import sys, gymnasium as gym; " + first +
            "env = gym.make('singlib:singlib/SingulationLatent-v0'); obs, info = env.reset(seed=0); "
            "print(type(env.unwrapped).__name__, obs.shape)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["SingulationLatentEnv", "(260,)"]


def test_stable_baselines3_td3_mlp_policy_builds_from_the_flat_id_alone_and_learns():
    sb3 = pytest.importorskip("stable_baselines3", reason=NO_SB3)
    import torch

    torch.set_num_threads(1)
    model = sb3.TD3("MlpPolicy", singlib.LATENT_ENV_ID, buffer_size=1000, learning_starts=100, batch_size=64,
                    policy_kwargs={"net_arch": [64, 64]}, seed=0, device="cpu")
    assert model.observation_space.shape == (260,)
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300 and model._n_updates >= 100
    assert any(not torch.equal(a, b) for a, b in zip(before, model.actor.parameters(), strict=True))
    action, _ = model.predict(model.env.reset(), deterministic=True)
    assert action.shape == (1, 2) and np.all(np.abs(action) <= 1)


# --- videos ----------------------------------------------------------------------------------------------------
def test_a_video_shows_the_pushes_moving_at_the_true_frame_rate_and_gymnasiums_record_video_one_frame_a_push(
        tmp_path):
    pytest.importorskip("moviepy", reason="moviepy is not installed (pip install -e '.[video]')")
    import imageio_ffmpeg  # moviepy's own dependency

    from gymnasium.wrappers import RecordVideo

    actions = [(0.3, -0.2), (-0.7, 0.9), (0.95, 0.1)]
    env = RecordPushVideo(gym.make(singlib.ENV_ID, render_mode="rgb_array_list", render_size=64),
                          tmp_path / "motion", name_prefix="push")
    env.reset(seed=4)
    for a in actions:
        *_, terminated, truncated, _ = env.step(a)
        assert not (terminated or truncated)
    env.close()
    assert env.videos == [tmp_path / "motion" / "push-episode-0.mp4"]
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(env.videos[0]))
    twin = gym.make(singlib.ENV_ID, render_mode="rgb_array_list", render_size=64)
    twin.reset(seed=4)
    rendered = len(twin.render()) + sum(len((twin.step(a), twin.render())[1]) for a in actions)
    assert frames == rendered > 5 * (len(actions) + 1), "every push's stroke and settling, not one frame a push"
    assert frames / seconds == pytest.approx(24, rel=0.05)

    stills = RecordVideo(gym.make(singlib.ENV_ID, render_mode="rgb_array", render_size=64), str(tmp_path / "stills"),
                         episode_trigger=lambda episode: True, disable_logger=True)
    stills.reset(seed=4)
    for a in actions:
        stills.step(a)
    stills.close()
    [still_video] = (tmp_path / "stills").glob("*.mp4")
    still_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(still_video))
    assert still_frames == len(actions) + 1, "Gymnasium's RecordVideo: one frame a reset and a step"


def test_record_push_video_says_what_it_needs():
    with pytest.raises(ValueError, match="render_mode='rgb_array_list'"):
        RecordPushVideo(gym.make(singlib.ENV_ID, render_mode="rgb_array"), "videos")


# --- the CleanRL-style DDPG of experiments/ -------------------------------------------------------------------
def _ddpg_script():
    return load_experiment("ddpg_latent")


def test_the_cleanrl_style_ddpg_trains_on_the_flat_id_and_reports_speed_and_success(tmp_path, capsys):
    ddpg = _ddpg_script()
    ddpg.main(["--total-timesteps", "60", "--learning-starts", "20", "--batch-size", "16", "--hidden", "32",
               "--eval-scenes", "2", "--out", str(tmp_path / "result.json")])
    result = json.loads((tmp_path / "result.json").read_text(encoding="utf-8"))
    assert result["env_id"] == "singlib:singlib/SingulationLatent-v0"
    assert result["pushes"] == 60 and result["critic_updates"] == 40 and result["episodes"] >= 1
    assert result["pushes_per_second"] > 0 and result["env_alone_pushes_per_second"] > 0
    assert result["eval_scenes"] == 2 and {result["eval_success"], result["random_success"]} <= {0.0, 0.5, 1.0}
    printed = capsys.readouterr().out
    assert "DDPG on singlib:singlib/SingulationLatent-v0: 60 pushes in" in printed
    assert "success on 2 evaluation scenes: trained" in printed


def test_the_ddpg_script_refuses_bad_arguments_and_image_ids():
    ddpg = _ddpg_script()
    with pytest.raises(SystemExit):
        ddpg.parse_args(["--total-timesteps", "0"])
    with pytest.raises(SystemExit, match="needs a flat Box"):
        ddpg.train(ddpg.parse_args(["--env-id", singlib.ENV_ID, "--total-timesteps", "1"]))


def test_the_latent_env_encodes_with_one_torch_thread_and_leaves_the_callers_count(monkeypatch):
    """One image a step: the encoder uses ENCODER_THREADS (1) for it, the caller's torch keeps its own count, and
    torch_threads=None leaves torch as it is."""
    import torch

    from singlib.wrappers import ENCODER_THREADS, SingulationLatentEnv

    seen = []
    env = SingulationLatentEnv()
    original = type(env.actor_input).__call__

    def recording(self, *args, **kwargs):
        seen.append(torch.get_num_threads())
        return original(self, *args, **kwargs)

    monkeypatch.setattr(type(env.actor_input), "__call__", recording)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        env.reset(seed=3)
        env.step([0.1, 0.0])
        assert seen == [ENCODER_THREADS] * 2 == [1, 1] and torch.get_num_threads() == 2
        unlimited = SingulationLatentEnv(torch_threads=None)
        seen.clear()
        unlimited.reset(seed=3)
        assert seen == [2]
    finally:
        torch.set_num_threads(before)
