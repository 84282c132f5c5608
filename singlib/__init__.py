"""singlib: singulating a target box from clutter by pushing, after Kiatos et al.

Importing singlib registers the Gymnasium environment ``singlib/Singulation-v0``.
"""

import gymnasium as _gym

from .config import SingulationConfig
from .env import SingulationEnv
from .geometry import Box

__version__ = "0.1.0"
ENV_ID = "singlib/Singulation-v0"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="singlib.env:SingulationEnv", max_episode_steps=None)

__all__ = ["ENV_ID", "Box", "SingulationConfig", "SingulationEnv", "__version__"]
