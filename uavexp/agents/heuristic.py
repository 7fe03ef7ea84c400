"""Baseline policies that read only the observation, with SB3's ``predict`` signature.

:class:`ClimbCruisePolicy` is the hand-written climb-and-cruise rule of docs/model.md ('World'):
climb to the ceiling, fly the longer horizontal axis towards the current goal
(target or charging station, by the task flag), switch axis when the sensor
ahead reports an obstacle taller than the UAV, then descend onto the goal. It
works on the default and extended observation layouts (their first 25 entries agree).

Example:
    >>> import gymnasium as gym, uavexp
    >>> env = gym.make("uavexp/UAVNav-v0", n_obstacles=0)
    >>> obs, _ = env.reset(seed=1)
    >>> policy = ClimbCruisePolicy.for_env(env)
    >>> action, _ = policy.predict(obs)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uavexp.sim.config import SimConfig
from uavexp.sim.rule import ClimbCruise


class RandomPolicy:
    """Uniformly random actions."""

    #: Its actions draw random numbers: the evaluation runs it in one process
    #: (see ``uavexp.experiment.evaluate.evaluate``).
    stochastic = True

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return self.rng.integers(0, 7, size=np.shape(obs)[:-1]), state


class ClimbCruisePolicy:
    """Climb, cruise along the longer axis to the goal, descend (:class:`uavexp.sim.rule.ClimbCruise`).
    Vectorised over a batch."""

    def __init__(self, config: SimConfig) -> None:
        self.rule = ClimbCruise(config.world)

    @classmethod
    def for_env(cls, env: Any) -> ClimbCruisePolicy:
        return cls(env.unwrapped.config)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        """Actions for a batch (B, D) of observations, or one action for a single (D,) observation."""
        single = np.ndim(obs) == 1
        action = self.rule.actions(np.atleast_2d(obs))
        return (action[0] if single else action), state
