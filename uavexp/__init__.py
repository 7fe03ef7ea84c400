"""uavexp: energy-aware UAV navigation with deep reinforcement learning.

Importing the package registers the Gymnasium env ``uavexp/UAVNav-v0`` (and its
batched ``vector_entry_point``).
"""

from typing import TYPE_CHECKING

import gymnasium as gym

from uavexp.envs import ENV_ID

if TYPE_CHECKING:
    from uavexp.policies import ShippedPolicy

__version__ = "0.1.0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="uavexp.envs.uav_env:UAVNavEnv",
        vector_entry_point="uavexp.envs.vector_env:UAVNavVectorEnv",
    )


def load_policy(name: str = "default") -> "ShippedPolicy":  # imported lazily (keeps the import light)
    """The policy shipped in the package: SB3's ``predict`` and the ``env_kwargs`` of the env it expects.

    See :mod:`uavexp.policies`.
    """
    from uavexp.policies import load_policy as load

    return load(name)


__all__ = ["ENV_ID", "__version__", "load_policy"]
