"""Gymnasium and Stable-Baselines3 environments over the one simulation core."""

from uavexp.envs.uav_env import UAVNavEnv
from uavexp.envs.vector_env import UAVNavVectorEnv

ENV_ID = "uavexp/UAVNav-v0"

__all__ = ["ENV_ID", "UAVNavEnv", "UAVNavVectorEnv"]
