"""singlib: singulating a target box from clutter by pushing, after Kiatos et al.

Importing singlib registers two Gymnasium environments (``help(singlib.SingulationEnv)`` is the card):
``singlib/Singulation-v0`` (image observations) and ``singlib/SingulationLatent-v0`` (the paper's actor input, a
flat ``Box((260,), float32)``). Command-line tools that take an id alone can name ``singlib:singlib/...``: Gymnasium
imports the module before the part after the colon.

The package is flat, in layers (``LAYERS``, bottom first). A module imports only from its own layer or the ones
below it, never from above, so each layer can be read, tested and reused without the ones on top of it
(``tests/test_architecture.py`` checks every import, including those inside functions):

1. **core** -- ``config`` (every stage's constants and defaults, the fast-mode flag), ``files`` (atomic writes,
   JSON, digests, loading with one-line errors), ``processes`` (worker pools whose workers die with their parent),
   ``stats`` (the intervals and tests of the evaluation: Wilson, two-proportion, Welch, power, bootstrap);
2. **world** -- the simulated table: ``geometry``, ``sim``, ``scene``, ``observation``, ``actions``, ``push``,
   ``terminal``, and the pictures of it, ``render`` and ``plotting``; ``shifts`` (shifted worlds: other scene
   distributions and sensing errors);
3. **heuristics** -- the empty space map, ES and LES;
4. **task** -- what the paper defines on top of the world and the heuristics: ``rewards`` (the shaped ones need
   the heuristics' direction), ``env`` (the Gymnasium environment), ``policies`` (the interface, random, ES/LES)
   and ``rollout`` (the scene sets and one recorded episode);
5. **learning** -- ``device`` (CPU or GPU), ``dataset``, ``autoencoder``, ``ddpg`` (the algorithm: networks,
   losses, one step), ``compiled_step`` (that step written out by hand and compiled, opt-in), ``ddpg_training``
   (its epoch loop, checkpoints, resume, agent files, log), ``ensemble`` (K agents as one batched model),
   ``actor_input``, ``agents`` (learned policies, ``make_policy``, the shipped models),
   ``training``, ``wrappers`` (the actor's input as a Gymnasium observation);
6. **paper** -- ``evaluation``, ``similarity``, ``figures``, ``reproduce``, ``beyond`` (the agents beyond the
   paper: behaviour cloning and DDPG+BC on the run's data);
7. **front** -- ``cli``, ``course`` (the notebooks copied into a folder of yours), ``demo``, ``widgets``,
   ``bench``, ``exercises`` (the graders of the course), ``grading`` (the instructor's grade of a learner's policy,
   which runs in its own process, ``grading_child``).
"""

import gymnasium as _gym

from .config import FAST, SingulationConfig, __version__
from .env import SingulationEnv
from .geometry import Box

ENV_ID = "singlib/Singulation-v0"
LATENT_ENV_ID = "singlib/SingulationLatent-v0"

LAYERS = (
    ("core", ("config", "files", "processes", "stats")),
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

# gym.make wraps the env in a TimeLimit of max_episode_steps; the env truncates at the same push itself.
# The latent env's module (torch, the autoencoder) is imported only when that id is made.
# The 3D twin's module (PyBullet, the optional extra "twin") likewise.
for _id, _entry_point in ((ENV_ID, "singlib.env:SingulationEnv"),
                          (LATENT_ENV_ID, "singlib.wrappers:SingulationLatentEnv"),
                          ("singlib/Singulation3D-v0", "singlib.twin:Singulation3DEnv")):
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=_entry_point, max_episode_steps=SingulationConfig().max_steps)

__all__ = ["ENV_ID", "FAST", "LATENT_ENV_ID", "LAYERS", "Box", "SingulationConfig", "SingulationEnv", "__version__"]
