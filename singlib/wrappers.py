"""The env for other RL libraries: the paper's actor input as a flat observation, and videos of moving pushes.

* ``SingulationLatentEnv`` (the id ``singlib/SingulationLatent-v0``): a ``SingulationEnv`` whose observation is
  what the paper's actor sees: the shipped autoencoder's latent of V, standardised by the scaler saved with it,
  followed by the 4 edge distances, a flat ``Box((latent_dim + 4,), float32)`` of 260 numbers, with finite
  bounds that hold for any V (``latent_bounds``). A small MLP
  policy of any library (Stable-Baselines3's ``MlpPolicy``, CleanRL's DDPG, TD3 or SAC) then learns at the
  speed of an MLP instead of flattening a 128 x 128 image: ``gym.make("singlib/SingulationLatent-v0")`` or, on
  a command line, ``--env-id singlib:singlib/SingulationLatent-v0``.
* ``LatentObservation(env)``: the same observation as a wrapper of an env made otherwise.
* ``RecordPushVideo(env, folder)``: an MP4 an episode in which the pushes move, at the true frame rate.

The vector is built by ``ActorInput``, the same code that computes the inputs of the agents this library
trains, so a policy trained here and a ``LearnedPolicy`` see identical numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from .actor_input import ActorInput
from .agents import shipped_model
from .autoencoder import torch_threads
from .config import SingulationConfig
from .env import SingulationEnv
from .observation import codes_from_visual_state, observation_bounds


def latent_bounds(actor_input: ActorInput) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (low, high), float32 (latent_dim,) each, that hold the standardised latent of every possible V.

    Interval arithmetic through the encoder, from V in [0, 1] at every pixel: a convolution or linear layer
    maps the box centre c and half-width r to W c + b and |W| r, a ReLU (and a monotone latent activation)
    maps the ends; the result is widened by 1e-3 (relative and absolute) for float rounding. The bounds are
    loose (any V, not just those of real scenes) but finite and true. A non-monotone latent activation
    (layernorm) gets infinite bounds.
    """
    model, scaler = actor_input.model, actor_input.scaler
    latent_dim = actor_input.config.latent_dim
    if actor_input.config.latent_activation not in ("none", "relu", "tanh"):
        return np.full(latent_dim, -np.inf, np.float32), np.full(latent_dim, np.inf, np.float32)
    size = actor_input.config.image_size
    parameter = next(model.parameters())
    low = torch.zeros((1, 1, size, size), dtype=parameter.dtype, device=parameter.device)
    high = torch.ones_like(low)
    with torch.no_grad():
        for layer in [*model.encoder, model.latent_activation]:
            if isinstance(layer, (torch.nn.Conv2d, torch.nn.Linear)):
                centre, radius = (high + low) / 2, (high - low) / 2
                centre = layer(centre)
                weight = layer.weight.abs()
                if isinstance(layer, torch.nn.Conv2d):
                    radius = torch.nn.functional.conv2d(radius, weight, None, layer.stride, layer.padding)
                else:
                    radius = radius @ weight.T
                low, high = centre - radius, centre + radius
            else:  # ReLU, Flatten, Identity, Tanh: monotone, element by element or a reshape
                low, high = layer(low), layer(high)
    low, high = (bound.double().cpu().numpy()[0] for bound in (low, high))
    low, high = low - 1e-3 * (1 + np.abs(low)), high + 1e-3 * (1 + np.abs(high))
    return scaler.transform(low.astype(np.float32)), scaler.transform(high.astype(np.float32))


def latent_space(actor_input: ActorInput, config: SingulationConfig) -> spaces.Box:
    """``Box((latent_dim + 4,), float32)``: the latent within ``latent_bounds``, then the edge distances
    within their real bounds."""
    latent_low, latent_high = latent_bounds(actor_input)
    edge_low, edge_high = observation_bounds(config)["edge_distances"]
    return spaces.Box(np.concatenate([latent_low, edge_low]), np.concatenate([latent_high, edge_high]),
                      dtype=np.float32)


ENCODER_THREADS = 1
"""Torch threads the latent env's encoder uses for one state, unless the caller gives ``torch_threads``: one image
is too small a job to share, and with torch's default (every core) a busy 2-core machine spends 4-8x longer on it
(``benchmarks/bench_latent_threads.py``); vector envs of several processes would multiply the contention. The count
is set for the encoding only and restored after it: the caller's own torch (its learner) keeps its threads."""


def latent_observation(actor_input: ActorInput, views: dict, threads: int | None = ENCODER_THREADS) -> np.ndarray:
    """The actor input (latent_dim + 4,) float32 of one state's views (``SingulationEnv.state_views()``), encoded
    with ``threads`` torch threads (None: torch's current count)."""
    codes = codes_from_visual_state(views["visual_state"])[None]
    with torch_threads(threads):
        return actor_input(codes, np.asarray(views["edge_distances"])[None])[0]


def _actor_input(autoencoder_path) -> ActorInput:
    return ActorInput(shipped_model("autoencoder") if autoencoder_path is None else autoencoder_path)


class SingulationLatentEnv(SingulationEnv):
    """``singlib/SingulationLatent-v0``: the env with the paper's actor input as its observation.

    Observation: ``Box((260,), float32)``, the standardised autoencoder latent of V (256, within
    ``latent_bounds``) and the 4 edge distances (the card of ``SingulationEnv``, "Observation Space").
    Everything else (actions, rewards, endings, info, rendering, pickling) is ``SingulationEnv``'s.

    Arguments: those of ``SingulationEnv`` except ``observation``; ``autoencoder_path``: a file written by
    ``singlib train-ae`` (default None: the shipped autoencoder); ``torch_threads``: the encoder's torch threads
    (default ``ENCODER_THREADS``, 1; None: torch's current count). The env pickles the path, not the network,
    and loads the file again on unpickling.
    """

    def __init__(self, config: SingulationConfig | None = None, reward: str = "sparse",
                 render_mode: str | None = None, render_size: int = 384, record_frames: bool = False,
                 info_maps: bool = True, autoencoder_path=None, torch_threads: int | None = ENCODER_THREADS):
        # The base class builds one of its own modes; its observation space is replaced right after.
        super().__init__(config, reward, render_mode, render_size, "float", record_frames, info_maps)
        self.autoencoder_path = autoencoder_path
        self.torch_threads = torch_threads
        self.actor_input = _actor_input(autoencoder_path)
        self.observation_mode = "latent"
        self.observation_space = latent_space(self.actor_input, self.config)

    def _observation(self) -> np.ndarray:
        return latent_observation(self.actor_input, self._views, self.torch_threads)

    def __getstate__(self) -> dict:
        state = super().__getstate__()
        del state["actor_input"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.actor_input = _actor_input(state["autoencoder_path"])
        super().__setstate__(state)


class LatentObservation(gym.Wrapper):
    """Observation = standardised autoencoder latent of V + edge distances, ``Box((latent_dim + 4,), float32)``.

    env: a ``SingulationEnv`` (or a wrapper of one), of any observation mode and ``info_maps``. The latent is
    computed from the unwrapped env's state (``state_views()``). autoencoder_path: a file written by
    ``singlib train-ae``; default the shipped autoencoder. torch_threads: the encoder's (``SingulationLatentEnv``).
    ``gym.make("singlib/SingulationLatent-v0")`` gives the same observations without a wrapper.
    """

    def __init__(self, env: gym.Env, autoencoder_path=None, torch_threads: int | None = ENCODER_THREADS):
        super().__init__(env)
        self.torch_threads = torch_threads
        if not isinstance(env.unwrapped, SingulationEnv):
            raise ValueError(f"LatentObservation wraps a SingulationEnv, got {type(env.unwrapped).__name__}")
        self.actor_input = _actor_input(autoencoder_path)
        self.observation_space = latent_space(self.actor_input, env.unwrapped.config)

    def _latent(self) -> np.ndarray:
        return latent_observation(self.actor_input, self.env.unwrapped.state_views(), self.torch_threads)

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        return self._latent(), info

    def step(self, action):
        _, reward, terminated, truncated, info = self.env.step(action)
        return self._latent(), reward, terminated, truncated, info


def every_episode(episode: int) -> bool:
    """The default episode trigger of ``RecordPushVideo``: record every episode."""
    return True


class RecordPushVideo(gym.Wrapper):
    """Writes an MP4 of each chosen episode in which the pushes move: ``folder/<name_prefix>-episode-<k>.mp4``.

    env: an env made with ``render_mode="rgb_array_list"``; its frames (the start state, then each push's
    stroke and settling) play at ``metadata["render_fps"]``, 24 frames a simulated second, so the video runs
    in real time. episode_trigger: episode index (from 0) -> bool, which episodes to write (default: every
    one). A video is written when its episode ends (or at ``close()`` or the next ``reset()`` if it was cut
    short). Needs moviepy (``pip install "singlib[video]"``); uses ``gymnasium.utils.save_video``.

    Gymnasium's own ``RecordVideo`` keeps one frame a step whatever the render mode: a slide show of the
    pushes' end states (make the env with ``render_mode="rgb_array"`` for that).
    """

    def __init__(self, env: gym.Env, video_folder: str | Path, episode_trigger: Callable[[int], bool] | None = None,
                 name_prefix: str = "singulation"):
        super().__init__(env)
        if env.render_mode != "rgb_array_list":
            raise ValueError(f"RecordPushVideo needs an env made with render_mode='rgb_array_list', "
                             f"got {env.render_mode!r}")
        try:
            import moviepy  # noqa: F401  (only to fail now, with the fix, rather than at the end of an episode)
        except ImportError as error:
            raise gym.error.DependencyNotInstalled(
                f"RecordPushVideo writes videos with moviepy ({error}); pip install 'singlib[video]'") from None
        self.video_folder = Path(video_folder)
        self.episode_trigger = episode_trigger if episode_trigger is not None else every_episode
        self.name_prefix = name_prefix
        self.episode = -1
        self.videos: list[Path] = []
        """The videos written so far."""
        self._frames: list[np.ndarray] | None = None

    def reset(self, **kwargs):
        self._write()
        result = self.env.reset(**kwargs)
        self.episode += 1
        frames = self.env.render()
        self._frames = list(frames) if self.episode_trigger(self.episode) else None
        return result

    def step(self, action):
        result = self.env.step(action)
        frames = self.env.render()
        if self._frames is not None:
            self._frames.extend(frames)
        if result[2] or result[3]:
            self._write()
        return result

    def close(self):
        self._write()
        super().close()

    def _write(self) -> None:
        if not self._frames:
            return
        from gymnasium.utils.save_video import save_video  # imports moviepy

        frames, self._frames = self._frames, None
        save_video(frames, str(self.video_folder), episode_trigger=every_episode,
                   name_prefix=self.name_prefix, episode_index=self.episode, fps=self.metadata["render_fps"])
        self.videos.append(self.video_folder / f"{self.name_prefix}-episode-{self.episode}.mp4")
