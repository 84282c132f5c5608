"""The env for other libraries: the latent-observation wrapper and Stable-Baselines3 out of the box."""

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import singlib
from singlib.env import SingulationEnv
from singlib.actor_input import ActorInput
from singlib.agents import shipped_model
from singlib.observation import codes_from_visual_state
from singlib.wrappers import LatentObservation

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
    np.testing.assert_array_equal(a, b)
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
