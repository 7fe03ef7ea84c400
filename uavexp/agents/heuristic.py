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

UP, DOWN, FORWARD, BACKWARD, LEFT, RIGHT, HOVER = range(7)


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
    """Climb, cruise along the longer axis to the goal, descend. Vectorised over a batch."""

    def __init__(self, config: SimConfig) -> None:
        w = config.world
        if w.observation == "paper":
            raise ValueError(
                "ClimbCruisePolicy needs the battery, task flag and altitude: world.observation='paper' lacks them"
            )
        self.n_rays = w.n_rays
        self.size = w.size_m
        self.h_max = w.h_max_m
        self.half_stride = w.stride_m / 2.0
        self.clearance = 1.5 * w.stride_m / w.r_fov_m  # sensor reading (fraction of r_FOV) that blocks
        # Rays pointing along +x, +y, -x, -y.
        self.ray_of = {FORWARD: 0, LEFT: w.n_rays // 4, BACKWARD: w.n_rays // 2, RIGHT: 3 * w.n_rays // 4}

    @classmethod
    def for_env(cls, env: Any) -> ClimbCruisePolicy:
        return cls(env.unwrapped.config)

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        """Actions for a batch (B, D) of observations, or one action for a single (D,) observation."""
        single = np.ndim(obs) == 1
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        r = self.n_rays
        task_target = obs[:, r + 7] > 0.5
        goal = np.where(task_target[:, None], obs[:, r : r + 3], obs[:, r + 3 : r + 6]) * self.size
        altitude = obs[:, r + 8] * self.h_max
        dx, dy, dz = goal[:, 0], goal[:, 1], goal[:, 2]
        aligned = (np.abs(dx) <= self.half_stride) & (np.abs(dy) <= self.half_stride)
        action = np.full(len(obs), HOVER)
        # Over the goal: match its altitude.
        action[aligned & (dz > self.half_stride)] = UP
        action[aligned & (dz < -self.half_stride)] = DOWN
        cruising = ~aligned
        climb = cruising & (altitude < self.h_max - self.half_stride)
        x_first = np.abs(dx) >= np.abs(dy)
        ax_x = np.where(dx > 0, FORWARD, BACKWARD)
        ax_y = np.where(dy > 0, LEFT, RIGHT)
        first = np.where(x_first, ax_x, ax_y)
        second = np.where(x_first, ax_y, ax_x)
        second_useful = np.where(x_first, np.abs(dy) > self.half_stride, np.abs(dx) > self.half_stride)
        blocked = self._blocked(obs, first)
        move = np.where(blocked & second_useful, second, first)
        action[cruising] = np.where(climb, UP, move)[cruising]
        return (action[0] if single else action), state

    def _blocked(self, obs: np.ndarray, direction: np.ndarray) -> np.ndarray:
        rays = np.vectorize(self.ray_of.get)(direction)
        return obs[np.arange(len(obs)), rays] < self.clearance
