"""singlib: singulating a target box from clutter by pushing, after Kiatos et al.

Importing singlib registers three Gymnasium environments (``help(singlib.SingulationEnv)`` is the card):
``singlib/Singulation-v0`` (image observations), ``singlib/SingulationLatent-v0`` (the paper's actor input, a
flat ``Box((260,), float32)``) and ``singlib/Singulation3D-v0`` (the 3D twin, extra "twin"). Command-line tools that
take an id alone can name ``singlib:singlib/...``: Gymnasium imports the module before the part after the colon. On
Gymnasium 0.29 the ``gymnasium.envs`` entry point (``pyproject.toml``) registers them on ``import gymnasium`` too;
Gymnasium 1.x dropped plugins. Importing singlib is light: the registration names its classes by strings, and the
names below (``singlib.SingulationEnv``, ``singlib.heuristics``, ...) load their modules when first used.

The package is flat, in layers (``LAYERS``, bottom first). A module imports only from its own layer or the ones
below it, never from above, so each layer can be read, tested and reused without the ones on top of it
(``tests/test_architecture.py`` checks every import, including those inside functions):

1. **core** -- ``config`` (every stage's constants and defaults, the fast-mode flag), ``registration`` (the
   Gymnasium ids), ``files`` (atomic writes,
   JSON, digests, loading with one-line errors), ``processes`` (worker pools whose workers die with their parent),
   ``stats`` (the intervals and tests of the evaluation: Wilson, two-proportion, Welch, power, bootstrap);
2. **world** -- the simulated table: ``geometry``, ``sim``, ``scene``, ``observation``, ``actions``, ``push``,
   ``terminal``, and the pictures of it, ``render`` and ``plotting``; ``shifts`` (shifted worlds: other scene
   distributions and sensing errors);
3. **heuristics** -- ``heuristics``: the empty space map, ES and LES;
4. **task** -- what the paper defines on top of the world and the heuristics: ``rewards`` (the shaped ones need
   the heuristics' direction), ``env`` (the Gymnasium environment), ``policies`` (the interface, random, ES/LES)
   and ``rollout`` (the scene sets and one recorded episode); ``twin`` (the same world in 3D PyBullet, the optional
   extra ``twin``);
5. **learning** -- ``device`` (CPU or GPU), ``dataset``, ``autoencoder``, ``ddpg`` (the algorithm: networks,
   losses, one step), ``compiled_step`` (that step written out by hand and compiled, opt-in), ``ddpg_training``
   (its epoch loop, checkpoints, resume, agent files, log), ``ensemble`` (K agents as one batched model),
   ``actor_input``, ``agents`` (learned policies, ``make_policy``, the shipped models),
   ``training``, ``wrappers`` (the actor's input as a Gymnasium observation);
6. **paper** -- ``evaluation``, ``similarity``, ``figures``, ``reproduce``, ``beyond`` (the agents beyond the
   paper: behaviour cloning and DDPG+BC on the run's data), ``minari_export`` (the offline dataset as a Minari
   dataset);
7. **front** -- ``cli``, ``course`` (the notebooks copied into a folder of yours), ``demo``, ``widgets``,
   ``bench``, ``exercises`` (the graders of the course), ``grading`` (the instructor's grade of a learner's policy,
   which runs in its own process, ``grading_child``).
"""

import importlib as _importlib
from typing import TYPE_CHECKING

from .config import FAST, SingulationConfig, __version__
from .registration import ENV_ID, ENVIRONMENTS, LATENT_ENV_ID, register_envs

LAYERS = (
    ("core", ("config", "registration", "files", "processes", "stats")),
    ("world", ("geometry", "sim", "scene", "observation", "actions", "push", "terminal", "render", "plotting",
               "shifts")),
    ("heuristics", ("heuristics",)),
    ("task", ("rewards", "env", "policies", "rollout", "twin")),
    ("learning", ("device", "dataset", "autoencoder", "ddpg", "compiled_step", "ddpg_training", "ensemble",
                  "actor_input", "agents", "training", "wrappers")),
    ("paper", ("evaluation", "similarity", "figures", "reproduce", "beyond", "minari_export")),
    ("front", ("cli", "course", "demo", "widgets", "bench", "exercises", "grading", "grading_child")),
)
"""The package's layers, bottom first: a module imports only from its own layer or those below."""

register_envs()

if TYPE_CHECKING:                       # for readers and type checkers; at run time they load when first used
    from .env import SingulationEnv
    from .geometry import Box

_LAZY_NAMES = {"SingulationEnv": "env", "Box": "geometry"}
"""Names of the package loaded from their module when first used, so that ``import singlib`` stays light."""

_SUBMODULES = frozenset(name for _, modules in LAYERS for name in modules)


def __getattr__(name: str):
    """``singlib.SingulationEnv``, ``singlib.Box`` and every module of ``LAYERS`` (``singlib.heuristics``, ...)."""
    if name in _LAZY_NAMES:
        return getattr(_importlib.import_module(f".{_LAZY_NAMES[name]}", __name__), name)
    if name in _SUBMODULES:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'singlib' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY_NAMES) | _SUBMODULES)


__all__ = ["ENVIRONMENTS", "ENV_ID", "FAST", "LATENT_ENV_ID", "LAYERS", "Box", "SingulationConfig", "SingulationEnv",
           "__version__", "register_envs"]
