"""The climb-and-cruise rule on observation vectors: the heuristic's decision, and the ``hinted`` observation's hint.

The rule (docs/model.md, 'World'): climb to the ceiling, fly the longer horizontal axis towards the
current goal (target or charging station, by the task flag), switch to the other axis when the range sensor
ahead reads an obstacle closer than 1.5 strides, then, over the goal, match its altitude. It reads only
entries of the observation every layout but ``paper`` starts with (the sensors, the goal offsets, the task
flag, the altitude): no map, no state. :class:`uavexp.agents.ClimbCruisePolicy` is this rule with SB3's
``predict``; the ``hinted`` observation (:mod:`uavexp.sim.observation`) appends its move as a one-hot block,
computed from the same vector, so the hint is the heuristic's action bit for bit.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> rule = ClimbCruise(WorldConfig())
    >>> obs = np.zeros((1, 25), dtype=np.float32)
    >>> obs[0, :16] = 1.0  # no obstacle in sight
    >>> obs[0, 16:19] = [0.5, 0.1, 0.0]  # the target 500 m ahead in x, 100 m in y
    >>> obs[0, 23], obs[0, 24] = 1.0, 30.0 / 160.0  # the task is the target; at 30 m of the 160 m ceiling
    >>> rule.actions(obs).tolist()  # below the ceiling: climb first
    [0]
    >>> obs[0, 24] = 1.0
    >>> rule.actions(obs).tolist()  # at the ceiling: forward (+x), the longer axis
    [2]
"""

from __future__ import annotations

import numpy as np

from uavexp.sim.config import WorldConfig

#: The actions, in the dynamics' order (:data:`uavexp.sim.core.MOVES`, hover last).
UP, DOWN, FORWARD, BACKWARD, LEFT, RIGHT, HOVER = range(7)


class ClimbCruise:
    """The climb-and-cruise rule of one world config, vectorised over a batch of observations.

    :param world: the world config (not the ``paper`` observation: the rule reads the battery block's task
        flag and altitude).
    """

    def __init__(self, world: WorldConfig) -> None:
        if world.observation == "paper":
            raise ValueError(
                "the climb-and-cruise rule needs the task flag and altitude: world.observation='paper' lacks them"
            )
        self.n_rays = world.n_rays
        self.size = world.size_m
        self.h_max = world.h_max_m
        self.half_stride = world.stride_m / 2.0
        self.clearance = 1.5 * world.stride_m / world.r_fov_m  # sensor reading (fraction of r_FOV) that blocks
        # The ray along each action's direction: +x, -x, +y, -y for forward, backward, left, right.
        self.ray_of = np.zeros(7, dtype=np.intp)
        r = world.n_rays
        self.ray_of[[FORWARD, LEFT, BACKWARD, RIGHT]] = [0, r // 4, r // 2, 3 * r // 4]

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """The rule's action (B,) of each observation vector of ``obs`` (B, D)."""
        obs = np.asarray(obs, dtype=float)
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
        blocked = obs[np.arange(len(obs)), self.ray_of[first]] < self.clearance
        move = np.where(blocked & second_useful, second, first)
        action[cruising] = np.where(climb, UP, move)[cruising]
        return action
