"""The batched Gymnasium vector env: all worlds stepped in one call of the core.

Registered as the ``vector_entry_point`` of ``uavexp/UAVNav-v0``:

Example:
    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import uavexp
    >>> envs = gym.make_vec("uavexp/UAVNav-v0", num_envs=64, vectorization_mode="vector_entry_point")
    >>> obs, infos = envs.reset(seed=0)
    >>> obs.shape
    (64, 25)
    >>> obs, rewards, terminated, truncated, infos = envs.step(np.full(64, 6))

World i of ``reset(seed=s)`` is seeded ``s + i``, as Gymnasium's SyncVectorEnv
seeds its sub-envs, so it follows exactly the trajectory of a single env reset
with seed ``s + i``. Auto-reset follows ``autoreset_mode`` (next step by
default, as in Gymnasium; same step is available).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from uavexp.envs.uav_env import make_spaces
from uavexp.sim.config import SimConfig, make_config
from uavexp.sim.core import INFO_KEYS, BatchSim
from uavexp.sim.world import parse_scenario


def batch_info(sim: BatchSim, idx: np.ndarray | slice = slice(None)) -> dict[str, np.ndarray]:
    """The contract's info keys for worlds ``idx``, as arrays (:meth:`BatchSim.batch_info`)."""
    return sim.batch_info(idx)


def seed_generators(seed: int | Sequence[int | None] | None, n: int) -> list[np.random.Generator]:
    """One generator per world: ``seed + i``, a list of seeds, or fresh entropy."""
    if seed is None or isinstance(seed, (int, np.integer)):
        seeds = [None if seed is None else int(seed) + i for i in range(n)]
    else:
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"invalid seed list of length {len(seeds)}: expected {n} seeds, one per world")
    return [seeding.np_random(s)[0] for s in seeds]


def parse_scenarios(options: dict[str, Any] | None, sim: BatchSim) -> list | None:
    """``options={"scenario": {...}}`` (every world) or ``{"scenarios": [...]}`` (one per world)."""
    if not options:
        return None
    unknown = set(options) - {"scenario", "scenarios", "reset_mask"}
    if unknown:
        raise ValueError(
            f"invalid reset option(s) {sorted(unknown)}: valid options are 'scenario', 'scenarios', 'reset_mask'"
        )
    if options.get("scenarios") is not None:
        specs = list(options["scenarios"])
        if len(specs) != sim.num_worlds:
            raise ValueError(f"invalid scenarios: {len(specs)} given, expected {sim.num_worlds} (one per world)")
        return [None if s is None else parse_scenario(s, sim.world) for s in specs]
    if options.get("scenario") is not None:
        scenario = parse_scenario(options["scenario"], sim.world)
        return [scenario] * sim.num_worlds
    return None


class UAVNavVectorEnv(VectorEnv):
    """``num_envs`` worlds stepped together; keyword arguments as for :class:`UAVNavEnv`."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        config: SimConfig | dict | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ):
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.DISABLED:
            raise ValueError("invalid autoreset_mode='Disabled': valid values are NextStep, SameStep")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.config = make_config(config, **kwargs)
        self.sim = BatchSim(self.config, num_worlds=num_envs)
        self.num_envs = self.sim.num_worlds
        self.single_observation_space, self.single_action_space = make_spaces(self.sim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        idx = np.arange(self.num_envs)
        mask = (options or {}).get("reset_mask")
        scenarios = parse_scenarios(options, self.sim)
        rngs = seed_generators(seed, self.num_envs) if (seed is not None or self.sim.rngs[0] is None) else None
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            idx = np.flatnonzero(mask)
            rngs = None if rngs is None else [rngs[i] for i in idx]
            scenarios = None if scenarios is None else [scenarios[i] for i in idx]
        obs_rows = self.sim.reset_worlds(idx, rngs=rngs, scenarios=scenarios)
        self._autoreset[idx] = False
        obs = self.sim.observe() if mask is not None else obs_rows
        return obs, self._infos()

    def _infos(self) -> dict[str, Any]:
        info: dict[str, Any] = batch_info(self.sim)
        true = np.ones(self.num_envs, dtype=bool)
        for key in INFO_KEYS:
            info[f"_{key}"] = true
        return info

    def step(self, actions):
        res = self.sim.step(actions)
        obs, reward = res.obs, res.reward
        terminated, truncated = res.terminated, res.truncated
        infos = self._infos()
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            redo = np.flatnonzero(self._autoreset)
            if redo.size:
                obs[redo] = self.sim.reset_worlds(redo)
                reward[redo] = 0.0
                terminated[redo] = False
                truncated[redo] = False
                for key, value in batch_info(self.sim, redo).items():
                    infos[key][redo] = value
            self._autoreset = terminated | truncated
        else:  # same step: the final observation and info go into infos
            done = np.flatnonzero(terminated | truncated)
            if done.size:
                final_obs = np.full(self.num_envs, None, dtype=object)
                final_obs[done] = list(obs[done])
                infos["final_obs"] = final_obs
                infos["final_info"] = {k: v.copy() for k, v in infos.items() if k in INFO_KEYS}
                mask = np.zeros(self.num_envs, dtype=bool)
                mask[done] = True
                infos["final_info"].update({f"_{k}": mask for k in INFO_KEYS})
                infos["_final_obs"] = infos["_final_info"] = mask
                obs[done] = self.sim.reset_worlds(done)
                for key, value in batch_info(self.sim, done).items():
                    infos[key][done] = value
        return obs, reward, terminated, truncated, infos
