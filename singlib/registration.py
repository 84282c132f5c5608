"""The Gymnasium ids singlib registers, and the registration itself (ids and class names only: nothing heavy).

``register_envs`` runs on ``import singlib`` and, on Gymnasium 0.29, from the ``gymnasium.envs`` entry point that
``pyproject.toml`` declares (0.29 imports every such plugin inside ``import gymnasium``; 1.x has no plugins).
"""

from __future__ import annotations

from .config import SingulationConfig

ENV_ID = "singlib/Singulation-v0"
"""The image env: the heightmap, mask and visual state as observations (``singlib.env.SingulationEnv``)."""
LATENT_ENV_ID = "singlib/SingulationLatent-v0"
"""The paper's actor input as a flat ``Box((260,), float32)`` (``singlib.wrappers.SingulationLatentEnv``)."""
TWIN_ENV_ID = "singlib/Singulation3D-v0"
"""The 3D twin in PyBullet (``singlib.twin.Singulation3DEnv``, the optional extra "twin")."""

ENVIRONMENTS = {ENV_ID: "singlib.env:SingulationEnv",
                LATENT_ENV_ID: "singlib.wrappers:SingulationLatentEnv",
                TWIN_ENV_ID: "singlib.twin:Singulation3DEnv"}
"""Every environment singlib registers: its id and its class (``module:name``, imported when the id is made)."""


def register_envs() -> None:
    """Register ``ENVIRONMENTS`` with Gymnasium (ids already registered are left as they are).

    ``gym.make`` wraps each env in a TimeLimit of ``max_episode_steps``; the env truncates at the same push itself.
    The image env's module (the world, SciPy), the latent env's (torch) and the twin's (PyBullet) are imported only
    when their id is made.
    """
    # Gymnasium is imported here, not at the top: `import singlib` first imports this module, then calls this
    # function, whose `import gymnasium` may load the 0.29 plugin, which imports this (by then complete) module
    # and calls this function again; the registry is read from its own module, complete while plugins load.
    from gymnasium.envs.registration import register, registry

    for env_id, entry_point in ENVIRONMENTS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, max_episode_steps=SingulationConfig().max_steps)
