"""The single-world Gymnasium environment: a batch of one over the simulation core.

Example:
    >>> import gymnasium as gym
    >>> import uavexp  # registers the env
    >>> env = gym.make("uavexp/UAVNav-v0", n_obstacles=10)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["task"] in ("target", "charge")
    ((25,), True)
    >>> obs, reward, terminated, truncated, info = env.step(6)  # hover
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uavexp.sim.config import SimConfig, make_config
from uavexp.sim.core import N_ACTIONS, BatchSim
from uavexp.sim.world import parse_scenario


def make_spaces(sim: BatchSim) -> tuple[spaces.Box, spaces.Discrete]:
    """Observation and action spaces of one world of ``sim``."""
    low, high = sim.observation_bounds()
    return spaces.Box(low=low, high=high, dtype=np.float32), spaces.Discrete(N_ACTIONS)


class UAVNavEnv(gym.Env[np.ndarray, np.int64]):
    """Energy-aware UAV navigation to a target with an optional charging detour.

    Keyword arguments are any world, energy, reward and selector setting (see
    :func:`uavexp.sim.config.make_config`), or ``config=`` a :class:`SimConfig`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: SimConfig | dict | None = None, render_mode: str | None = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"invalid render_mode={render_mode!r}: valid values are None, 'rgb_array'")
        self.config = make_config(config, **kwargs)
        self.sim = BatchSim(self.config, num_worlds=1)
        self.observation_space, self.action_space = make_spaces(self.sim)
        self.render_mode = render_mode
        self._path: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        scenario = None
        if options:
            unknown = set(options) - {"scenario"}
            if unknown:
                raise ValueError(f"invalid reset option(s) {sorted(unknown)}: the valid option is 'scenario'")
            if options.get("scenario") is not None:
                scenario = parse_scenario(options["scenario"], self.config.world)
        obs = self.sim.reset_worlds([0], rngs=[self.np_random], scenarios=[scenario])
        self._path = [self.sim.pos[0].copy()]
        return obs[0], self.sim.info(0)

    @property
    def scenario(self) -> dict[str, Any]:
        """The current episode's scenario as it began, as the dict ``reset(options={"scenario": ...})`` takes.

        Its battery is the one drawn at the reset, its boxes, velocities and wind those of the first step, so
        resetting to it replays the episode (:meth:`uavexp.sim.world.Scenario.to_dict`).
        """
        return self.sim.initial_scenario(0).to_dict()

    def step(self, action):
        res = self.sim.step(np.asarray(action).reshape(1))
        self._path.append(self.sim.pos[0].copy())
        return (
            res.obs[0],
            float(res.reward[0]),
            bool(res.terminated[0]),
            bool(res.truncated[0]),
            self.sim.info(0),
        )

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from uavexp.envs.render import render_top_view

        return render_top_view(self.sim, 0, np.array(self._path))
