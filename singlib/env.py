"""The Gymnasium environment ``singlib/Singulation-v0``: ``SingulationEnv``, whose docstring is the env card.

``help(singlib.SingulationEnv)`` prints the card; ``environment.md`` is its long form (the physics, the scene
draw, the deviations from the paper). ``singlib/SingulationLatent-v0`` (``singlib.wrappers.SingulationLatentEnv``)
is the same env with the paper's actor input as a flat observation.
"""

from __future__ import annotations

import copy
import numbers
import reprlib
from collections.abc import Mapping
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import rewards
from .actions import valid_action_to_push, validate_action
from .config import SingulationConfig
from .observation import observation_bounds, observe, visual_image
from .push import finger_lands_on_object, plan_push
from .render import FrameWindow, interactive_backend, no_window_message, render_frame, render_scene
from .scene import explicit_scene, random_scene, record_random_scene, replay_scene
from .shifts import applied_shifts, exact_sensor, make_sensor
from .sim import FRAME_RATE
from .terminal import terminal_reason

OBSERVATION_MODES = ("image", "pixels", "float", "privileged")
"""What ``step`` and ``reset`` return as the observation (the env card says what each holds)."""

RENDER_MODES = ("rgb_array", "rgb_array_list", "human")
"""The render modes (the env card, "Rendering")."""

STILLS_PER_SECOND = 2
"""``metadata["render_fps"]`` in ``"rgb_array"`` mode: one still a push, shown half a second each."""

MAP_KEYS = ("visual_state", "heightmap", "target_mask")
"""The 128 x 128 maps in ``info``, left out with ``info_maps=False`` (most of a step's pickled info, measured in
docs/gymnasium.md)."""

RESET_OPTIONS = ("objects",)
"""The keys ``reset(options=...)`` takes."""

_NO_WINDOW_SAID = False
"""Whether this process has said that ``render_mode="human"`` opens no window here (it says so once)."""


def observation_space(mode: str, config: SingulationConfig = SingulationConfig()) -> spaces.Space:
    """The observation space of a mode of OBSERVATION_MODES (bounds from ``observation_bounds``)."""
    n, bounds = config.image_size, observation_bounds(config)
    image = spaces.Box(0, 255, shape=(1, n, n), dtype=np.uint8)
    edges = spaces.Box(*bounds["edge_distances"], dtype=np.float32)
    if mode == "pixels":
        return image
    if mode == "image":
        return spaces.Dict({"visual_state": image, "edge_distances": edges})
    parts = {"visual_state": spaces.Box(0.0, 1.0, shape=(n, n), dtype=np.float32), "edge_distances": edges}
    if mode == "privileged":
        parts["full_state"] = spaces.Box(*bounds["full_state"], dtype=np.float32)
    return spaces.Dict(parts)


class SingulationEnv(gym.Env):
    """Push a target box out of clutter until it is singulated (``singlib/Singulation-v0``).

    ## Description
    The world of Kiatos et al., "Improved Reinforcement Learning Pushing Policies via Heuristic Rules", in a
    top-down pymunk simulation. A target box lies among 8-13 obstacle boxes (footprints 2-6 cm, heights 1-4 cm)
    on a 0.5 m x 0.5 m table. Each step is one push of the target by a robot finger; the goal is to *singulate*
    the target: to leave more than 3 cm between its footprint and every other box. The physics, the scene draw
    and every deviation from the paper are in ``environment.md``; every constant is a field of
    ``singlib.SingulationConfig``.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: a = (a0, a1), theta = pi * a0 (direction of the push in the world frame,
    from +x toward +y) and d = 0.02 + (a1 + 1) / 2 * 0.08 m. Anything but two real numbers (None, strings,
    booleans), NaN, infinity, a wrong shape or values outside [-1, 1] raise ValueError.

    ## Observation Space
    ``observation=`` picks what ``reset`` and ``step`` return:

    * ``"image"`` (default): ``Dict(visual_state=Box(0, 255, (1, 128, 128), uint8),
      edge_distances=Box(-1, 2, (4,), float32))``; V as a channel-first image (table 0, target 128,
      obstacle 255), the edges the target centre's distances to the right, left, top and bottom table edges
      / 0.5 m. Stable-Baselines3's ``MultiInputPolicy`` builds a CNN on it; a state takes 16 KiB in a buffer.
    * ``"pixels"``: the image alone, ``Box(0, 255, (1, 128, 128), uint8)``, for ``CnnPolicy``.
    * ``"float"``: ``Dict(visual_state=Box(0, 1, (128, 128), float32)`` in {0, 0.5, 1},
      ``edge_distances)``: V as the heuristics read it.
    * ``"privileged"``: ``"float"`` plus ``full_state`` (144 float32), the exact poses and sizes the paper's
      critic sees. Only an asymmetric actor-critic should use it: it is not what a robot's camera gives.

    The paper's actor input, a flat ``Box((260,), float32)`` (the shipped autoencoder's standardised latent
    of V + the 4 edge distances), is the id ``singlib/SingulationLatent-v0``
    (``singlib.wrappers.SingulationLatentEnv``), for any library's MLP policy. Bounds are real: a fallen
    target's centre is less than a table side past the edge.

    ## Rewards
    The paper's three (section IV-B; ``singlib.rewards``), chosen by ``reward``:

    * ``"sparse"`` (RL): +1 singulated, -1 fell, else -1/15;
    * ``"es"`` (RL-ES) and ``"les"`` (RL-LES): +1 singulated, -1 fell, else (-1 - e) / 30, with
      e = (1 - cos|theta_h - theta|) / 2 in [0, 1] the error of the push direction theta against the ES (or
      LES) direction theta_h in the state before the push: from -1/30 (along the heuristic) to -1/15 (against).

    No ``reward_threshold`` is registered: the return of a success depends on the scheme and on the number of
    pushes, and the measure the paper reports is the success rate (``info["terminal"] == "singulated"``).

    ## Starting State
    A random scene (``reset(seed=...)``, a non-negative int; environment.md, "Starting state"), or an explicit
    one (``reset(options={"objects": [...]})``). Random scenes are never singulated at reset.

    ## Episode End
    Terminated when singulated, fell (target centre off the table) or invalid (finger landing on an object);
    truncated after 15 pushes (``max_steps``), also when that push terminates, as Gymnasium's ``TimeLimit``
    does: ``gym.make`` registers ``max_episode_steps=15`` and returns the same answers. With a config of
    another ``max_steps``, pass ``max_episode_steps=config.max_steps`` to ``gym.make``. ``step`` after the end
    raises RuntimeError.

    ## Arguments
    ``SingulationEnv(config=None, reward="sparse", render_mode=None, render_size=384, observation="image",
    record_frames=False, info_maps=True)``, the same keywords through ``gym.make``:

    * ``config``: a ``SingulationConfig`` (None: the defaults, the paper's world);
    * ``reward``: ``"sparse"``, ``"es"`` or ``"les"`` (Rewards);
    * ``render_mode``: None, ``"rgb_array"``, ``"rgb_array_list"`` or ``"human"`` (Rendering);
    * ``render_size``: side of the rendered pictures, in pixels;
    * ``observation``: ``"image"``, ``"pixels"``, ``"float"`` or ``"privileged"`` (Observation Space);
    * ``record_frames``: True puts the motion in ``info["frames"]`` (Info); the physics is the same either way;
    * ``info_maps``: False leaves the three 128 x 128 maps (``visual_state``, ``heightmap``, ``target_mask``)
      out of ``info``, which a vector env's workers send through their pipes every step: the maps are most of
      its pickled size (measured in docs/gymnasium.md, "Lighter info", by ``benchmarks/bench_info.py``). The
      library's own code reads them: keep the default there.

    ``reset(seed=None, options=None)``: ``seed`` a non-negative int (a NumPy integer too) or None (continue the
    stream); ``options`` None or a dict whose only key is ``"objects"``: a list of dicts ``{"x", "y", "yaw",
    "half_extents": (l, w, h)}`` (m, rad), the first the target, at most 14, which must lie wholly on the table
    and not overlap; the target at least sqrt(2) pixels (2.8 mm) wide on each side. An explicit scene already
    singulated (a lone target) is allowed: ``info["scene"]["singulated"]`` says so and its first push ends the
    episode. Anything else raises a one-line ValueError.

    ## Info
    ``reset`` and ``step`` return ``info`` with:

    * ``visual_state`` (128, 128) float32 in {0, 0.5, 1} (V), ``heightmap`` (128, 128) float32 (m, the tallest
      box over each pixel), ``target_mask`` (128, 128) bool: unless ``info_maps=False``;
    * ``edge_distances`` (4,) float32 and ``full_state`` (144,) float32, whatever the observation mode;
    * ``terminal``: None, ``"singulated"``, ``"fell"``, ``"invalid"`` or ``"max_steps"`` (a ``str``);
    * ``pushes`` (pushes made), ``obstacles`` (obstacles on the table), ``boxes`` ((x, y, yaw, l, w, h) of every
      box on the table, target first; m, rad, half-extents);
    * after a reset: ``scene``, a dict of ``attempts``, ``hugged``, ``settled``, ``removed``, ``singulated``;
    * after a step: ``push`` (``theta`` rad, ``distance`` m, ``p1``, ``p2`` [x, y] m, ``offset`` m,
      ``push_height`` m), ``settled`` (the scene came to rest before the 3 s time-out), ``sim_steps`` (physics
      steps of the push);
    * with ``record_frames=True``: ``frames``, a list of ``singlib.sim.Frame`` (the start state after a reset;
      the finger's stroke and the settling at 24 frames per simulated second after a step), which
      ``singlib.render.animate_episode`` and ``write_gif`` play.

    ## Rendering
    ``render()`` before ``reset()`` raises RuntimeError. ``"rgb_array"``: the table now, (render_size,
    render_size, 3) uint8, obstacles shaded by height, the target red, the last push as the finger at p1 and an
    arrow to p2; ``metadata["render_fps"]`` is 2 (one still a push). ``"rgb_array_list"``: every frame of the
    motion since the last ``render()`` or ``reset()`` (the start state, then each push's stroke and settling),
    at the true rate ``metadata["render_fps"] = 24`` frames a simulated second: ``gymnasium.utils.save_video``
    and ``singlib.wrappers.RecordPushVideo`` write videos in which the pushes move (Gymnasium's ``RecordVideo``
    keeps one frame a step whatever the mode). ``"human"``: plays that motion in a matplotlib window during
    ``reset`` and ``step`` (no pygame); without a display (matplotlib's backend opens no window) the env
    warns once at construction, in one line, and shows nothing.
    Videos need moviepy: ``pip install "singlib[video]"``.

    ## Vectorized environment
    No special vector version: ``gym.make_vec("singlib/Singulation-v0", num_envs=4,
    vectorization_mode="async")`` (Gymnasium 1.x; ``gym.vector.AsyncVectorEnv`` on 0.29) runs copies in worker
    processes, under any start method. The env pickles with the standard library (a spawn ``Pool`` takes it):
    it pickles the seed and pushes of its episode and replays them on unpickling, so the copy continues
    bit-identically (pymunk's own pickle loses the solver's warm-start caches).

    ## Example
    >>> import gymnasium as gym
    >>> import singlib
    >>> env = gym.make("singlib/Singulation-v0", reward="es")
    >>> obs, info = env.reset(seed=7)
    >>> obs["visual_state"].shape, obs["visual_state"].dtype, obs["edge_distances"].shape
    ((1, 128, 128), dtype('uint8'), (4,))
    >>> obs, reward, terminated, truncated, info = env.step([0.25, 0.0])  # theta = pi/4, d = 6 cm
    >>> -1 / 15 <= reward <= -1 / 30 or info["terminal"] in ("singulated", "fell")
    True

    ## Version History
    * v0 (singlib 0.1.0): first version. Changed since, before any release: the settle also waits for
      overlaps; the default observation is ``"image"`` (the former one is ``"privileged"``); ``truncated``
      follows Gymnasium's ``TimeLimit``; registered with ``max_episode_steps = 15``; stricter input checks;
      stdlib pickling, the ``rgb_array_list`` and ``human`` render modes, ``info_maps``, and the flat id
      ``singlib/SingulationLatent-v0``. Episodes from the same seed and actions are unchanged by the last four.
    """

    metadata: ClassVar[dict] = {"render_modes": list(RENDER_MODES), "render_fps": FRAME_RATE}

    def __init__(self, config: SingulationConfig | None = None, reward: str = "sparse",
                 render_mode: str | None = None, render_size: int = 384, observation: str = "image",
                 record_frames: bool = False, info_maps: bool = True):
        self.config = config if config is not None else SingulationConfig()
        if not isinstance(self.config, SingulationConfig):
            raise ValueError(f"config must be a SingulationConfig, got {type(self.config).__name__}")
        self.reward_fn = rewards.reward_function(reward, self.config)
        self.reward_scheme = reward
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = int(render_size)
        # Per instance: the true rate of the motion frames, or the slide-show rate of one still a push.
        self.metadata = {**type(self).metadata,
                         "render_fps": STILLS_PER_SECOND if render_mode == "rgb_array" else FRAME_RATE}
        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation must be one of {OBSERVATION_MODES}, got {observation!r}")
        self.observation_mode = observation
        self.record_frames = bool(record_frames)
        self.info_maps = bool(info_maps)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = observation_space(observation, self.config)
        self.sim = None
        self.pushes = 0
        self.terminal = None
        self.last_plan = None
        self._views = None
        self._episode_start = None   # (scene generator before the draw, explicit objects or None), for pickling
        self._actions = []           # the validated actions of this episode, for pickling
        self._unrendered = []        # Frames not yet returned by render() in "rgb_array_list" mode
        self._scene_memory = None    # (config, {state before the draw: (recipe, state after, views)}): remember_scenes
        applied_shifts(self.config)  # a bad sensing error fails here, in one line
        self._sensor = exact_sensor  # the camera: exact unless the config has sensing errors (singlib.shifts)
        self._exact_visual_state = None
        self._window = self._open_window()

    # --- the Gymnasium API ------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: a random scene from ``seed`` or the explicit scene ``options["objects"]``.

        seed: a non-negative int, or None to continue the env's stream of scenes. options: None or
        ``{"objects": [{"x", "y", "yaw", "half_extents": (l, w, h)}, ...]}`` (m, rad; the first the target).
        Returns (observation, info) (the class docstring, "Observation Space" and "Info"); ValueError for a
        bad seed or option.
        """
        if seed is not None:
            if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer or None, got {reprlib.repr(seed)}")
            seed = int(seed)                                 # Gymnasium takes Python ints only
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict such as {{'objects': [...]}} or None, "
                             f"got {type(options).__name__} {reprlib.repr(options)}")
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; the only option is 'objects'")
        objects = copy.deepcopy(options.get("objects"))
        scene_rng = copy.deepcopy(self.np_random)
        facts = self._start(objects, self.np_random)
        self._episode_start = (scene_rng, objects)
        start = [self.sim.frame()]
        self._show(start, restart=True)
        extra = {"frames": start} if self.record_frames else {}
        return self._observation(), self._info(scene=facts, **extra)

    def step(self, action):
        """Push the target: action (2,) in [-1, 1] -> (observation, reward, terminated, truncated, info).

        RuntimeError before ``reset`` or after the episode's end; ValueError for a bad action (class
        docstring, "Action Space").
        """
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        if self.terminal is not None:
            raise RuntimeError(f"the episode has ended ({self.terminal}); call reset()")
        reward, info = self._push(validate_action(action))
        self._show(info.get("frames") or [])
        if not self.record_frames:
            info.pop("frames", None)
        terminated = self.terminal is not None and self.terminal.terminated
        # Truncated once max_steps pushes are made, even by a push that also ends the episode: the rule of
        # Gymnasium's TimeLimit, which gym.make adds, so the raw and the made env answer alike.
        truncated = self.pushes >= self.config.max_steps
        return self._observation(), float(reward), terminated, truncated, info

    def render(self):
        """The picture(s) of the render mode (class docstring, "Rendering"); None without a render mode.

        ``"rgb_array"``: (render_size, render_size, 3) uint8 of the table now. ``"rgb_array_list"``: a list of
        such images, every motion frame since the last render() or reset(). ``"human"``: shows the table now
        in the window, returns None. RuntimeError before ``reset``.
        """
        if self.render_mode is None:
            return None
        if self.sim is None:
            raise RuntimeError("call reset() before render()")
        if self.render_mode == "rgb_array_list":
            frames, self._unrendered = self._unrendered, []
            return [render_frame(frame, self.config, self.render_size) for frame in frames]
        image = render_scene(self.sim.boxes(), self.config, plan=self.last_plan, size=self.render_size)
        if self.render_mode == "human":
            if self._window is not None:
                self._window.show([image], self.metadata["render_fps"])
            else:
                self._no_window()
            return None
        return image

    def close(self):
        """Close the window of ``render_mode="human"``, if one was opened."""
        if self._window is not None:
            self._window.close()

    def state_views(self) -> dict:
        """Copies of the current state's views: visual_state, heightmap, target_mask, full_state, edge_distances.

        The same arrays as ``info`` (class docstring, "Info"), whatever ``info_maps`` says. RuntimeError
        before ``reset``.
        """
        if self._views is None:
            raise RuntimeError("call reset() before state_views()")
        return {name: view.copy() for name, view in self._views.items()}

    # --- pickling: the episode is replayed, so the copy continues bit-identically ------------
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for derived in ("sim", "_views", "_exact_visual_state", "_sensor", "last_plan", "pushes", "terminal",
                        "_window", "_scene_memory"):
            del state[derived]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.sim, self._views, self.last_plan, self.pushes, self.terminal = None, None, None, 0, None
        self._exact_visual_state, self._sensor, self._scene_memory = None, exact_sensor, None
        self._window = self._open_window()
        if self._episode_start is not None:
            actions, unrendered = self._actions, self._unrendered
            scene_rng, objects = self._episode_start
            self._start(objects, copy.deepcopy(scene_rng))
            for action in actions:
                self._push(action)
            self._unrendered = unrendered

    # --- helpers ---------------------------------------------------------------------------
    def _open_window(self) -> FrameWindow | None:
        """The window of ``render_mode="human"``; None in other modes and without a display (``_no_window``)."""
        if self.render_mode != "human" or interactive_backend() is None:
            return None
        return FrameWindow()

    def _no_window(self) -> None:
        """A human-mode env that has no window is about to show something: say why, once a process (checkers such
        as Gymnasium's ``check_env`` make a human-mode env at every call)."""
        global _NO_WINDOW_SAID
        if self.render_mode == "human" and self._window is None and not _NO_WINDOW_SAID:
            _NO_WINDOW_SAID = True
            gym.logger.warn(no_window_message())

    def remember_scenes(self) -> None:
        """From now on keep how every random scene was built (``singlib.scene.SceneRecipe``, a few KB) and its
        first observation (about 150 KB), keyed by the random state it was drawn from: a later reset from the
        same state (the same seed) replays the kept physics instead of drawing, testing and settling the scene
        again, and gives the same bodies and observation bit for bit and leaves the env's random stream where a
        full reset leaves it (tests/test_env.py). For resets of the same scenes over and over, as validation
        does every epoch: a kept scene's reset costs about half of a full one (docs/performance.md). The memory
        is not pickled."""
        if self._scene_memory is None:
            self._scene_memory = (self.config, {})

    def _random_scene(self, scene_rng: np.random.Generator) -> tuple:
        """``random_scene`` and the exact views of its first state, from the scene memory when it holds this
        random state (``remember_scenes``); the views are None where there is no memory."""
        if self._scene_memory is None:
            return (*random_scene(scene_rng, self.config), None)
        config, memory = self._scene_memory
        if config is not self.config:                # a recipe replays only under the config it was recorded with
            memory.clear()
            self._scene_memory = (self.config, memory)
        key = repr(scene_rng.bit_generator.state)
        kept = memory.get(key)
        if kept is None:
            sim, facts, recipe = record_random_scene(scene_rng, self.config)
            exact = observe(sim.boxes(), self.config)
            memory[key] = (recipe, scene_rng.bit_generator.state, {name: view.copy() for name, view in exact.items()})
            return sim, facts, exact
        recipe, state_after, kept_views = kept
        scene_rng.bit_generator.state = state_after
        return (*replay_scene(recipe, self.config), {name: view.copy() for name, view in kept_views.items()})

    def _start(self, objects, scene_rng: np.random.Generator) -> dict:
        """Build the scene (explicit objects, or drawn from scene_rng) and clear the episode; returns its facts."""
        self._sensor = make_sensor(self.config, scene_rng)   # draws nothing from scene_rng (a jumped copy)
        exact = None
        if objects is not None:
            self.sim, facts = explicit_scene(objects, self.config)
        else:
            self.sim, facts, exact = self._random_scene(scene_rng)
        self.pushes, self.terminal, self.last_plan, self._actions = 0, None, None, []
        self._see(self.sim.boxes(), exact)
        return facts

    def _push(self, action: np.ndarray) -> tuple[float, dict]:
        """One push of a validated action: moves the world, sets pushes, terminal, views; -> (reward, info).

        info holds ``frames`` when the motion is recorded (record_frames, or a render mode that shows it).
        """
        theta, distance = valid_action_to_push(action, self.config)
        before = self._exact_visual_state        # the rewards are defined on the exact V, not the sensed one
        boxes = self.sim.boxes()
        plan = plan_push(boxes, theta, distance, self.config)
        invalid = finger_lands_on_object(boxes, plan, self.config)
        steps_before = self.sim.steps
        settled = True
        recording = self.record_frames or self.render_mode == "rgb_array_list" or self._window is not None
        if recording:
            self.sim.start_recording()
        try:
            if not invalid:
                self.sim.push(plan.p1, plan.p2)
                settled = self.sim.settle()
        finally:
            extra = {"frames": self.sim.stop_recording()} if recording else {}
        self.pushes += 1
        self.last_plan = plan
        self._actions.append(np.array(action, copy=True))
        boxes = self.sim.boxes()
        self.terminal = terminal_reason(boxes, self.sim.target_fell(), invalid, self.pushes,
                                        self.config.singulation_distance, self.config.max_steps)
        self._see(boxes)
        reward = self.reward_fn(before, action, self.terminal)
        info = self._info(boxes, push=plan.as_dict(), settled=settled, sim_steps=self.sim.steps - steps_before,
                          **extra)
        return reward, info

    def _show(self, frames: list, restart: bool = False) -> None:
        """Hand motion frames to the render mode: kept for render() ("rgb_array_list") or played ("human")."""
        if self.render_mode == "rgb_array_list":
            self._unrendered = list(frames) if restart else self._unrendered + list(frames)
        elif self._window is not None and frames:
            self._window.show([render_frame(f, self.config, self.render_size) for f in frames],
                              self.metadata["render_fps"])
        elif frames:
            self._no_window()

    def _see(self, boxes, exact: dict | None = None):
        """The views of a state: what the policies see (through the sensor: the exact views unless the config
        has sensing errors) and the exact V the rewards are defined on. exact: ``observe(boxes)`` if known."""
        exact = observe(boxes, self.config) if exact is None else exact
        self._exact_visual_state, self._views = exact["visual_state"], self._sensor(exact)

    def _observation(self):
        views, mode = self._views, self.observation_mode
        if mode == "pixels":
            return visual_image(views["visual_state"])
        obs = {"visual_state": views["visual_state"].copy(), "edge_distances": views["edge_distances"].copy()}
        if mode == "image":
            obs["visual_state"] = visual_image(views["visual_state"])
        if mode == "privileged":
            obs["full_state"] = views["full_state"].copy()
        return obs

    def _info(self, boxes: list | None = None, **extra) -> dict:
        """The info dict of the state now (class docstring, "Info"); boxes: ``self.sim.boxes()`` if known."""
        views = self._views
        boxes = self.sim.boxes() if boxes is None else boxes
        maps = {name: views[name].copy() for name in MAP_KEYS} if self.info_maps else {}
        return {
            **maps,
            "full_state": views["full_state"].copy(),
            "edge_distances": views["edge_distances"].copy(),
            "terminal": self.terminal,
            "pushes": self.pushes,
            "obstacles": len(self.sim.obstacle_indices()),
            "boxes": [(b.x, b.y, b.yaw, b.half_length, b.half_width, b.half_height) for b in boxes],
            **extra,
        }
