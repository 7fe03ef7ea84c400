"""A Stable-Baselines3 ``VecEnv`` over the batched core: the fast path for training.

Episodes auto-reset in the same step, as SB3 expects: a finished world's info
holds ``terminal_observation`` and ``TimeLimit.truncated``, and the returned
observation is the first of its next episode. To keep the step cheap, infos of
worlds still flying are empty unless ``full_info=True``; the info of a
finished world always carries the contract keys (``outcome``, ``battery``,
``energy_used_j``, ``distance_m``, ``task``, ``charges``, ``position``).

Example:
    >>> import numpy as np
    >>> from uavexp.envs.sb3 import UAVNavVecEnv
    >>> venv = UAVNavVecEnv(num_envs=8, n_obstacles=5)
    >>> venv.seed(0)
    [0, 1, 2, 3, 4, 5, 6, 7]
    >>> obs = venv.reset()
    >>> obs, rewards, dones, infos = venv.step(np.full(8, 6))
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uavexp.envs.uav_env import make_spaces
from uavexp.envs.vector_env import parse_scenarios, seed_generators
from uavexp.sim.config import SimConfig, make_config
from uavexp.sim.core import BatchSim


class BatchVecEnv(VecEnv):
    """The VecEnv attribute interface of a batch stepped in one call: every world shares this object's
    attributes, and a method whose result has a row per world (:attr:`_PER_WORLD`) gives each index its row."""

    def _indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    #: Methods whose result has one row per world: ``env_method`` gives each index its row.
    _PER_WORLD = frozenset({"action_masks"})

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        if method_name in self._PER_WORLD:
            rows = getattr(self, method_name)(*method_args, **method_kwargs)
            return [rows[i] for i in self._indices(indices)]
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs


class UAVNavVecEnv(BatchVecEnv):
    """``num_envs`` worlds of one config, stepped in one call.

    ``obstacle_counts`` deals obstacle counts round-robin over the worlds (a
    training mix); by default every world has the config's ``n_obstacles``.
    """

    def __init__(
        self,
        num_envs: int,
        config: SimConfig | dict | None = None,
        full_info: bool = False,
        obstacle_counts: Sequence[int] | None = None,
        **kwargs: Any,
    ):
        self.config = make_config(config, **kwargs)
        self.sim = BatchSim(self.config, num_worlds=num_envs)
        if obstacle_counts is not None:
            counts = [int(n) for n in obstacle_counts]
            if not counts or min(counts) < 0:
                raise ValueError(f"invalid obstacle_counts={obstacle_counts!r}: expected non-negative integers")
            self.sim.obstacle_counts = np.resize(np.array(counts), self.sim.num_worlds)
        observation_space, action_space = make_spaces(self.sim)
        self.render_mode = None
        super().__init__(self.sim.num_worlds, observation_space, action_space)
        self.full_info = full_info
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        rngs = seed_generators(seeds, self.num_envs) if (seeds is not None or self.sim.rngs[0] is None) else None
        scenarios = None
        if any(self._options):
            for o in self._options:
                unknown = set(o or {}) - {"scenario"}
                if unknown:
                    raise ValueError(f"invalid reset option(s) {sorted(unknown)}: the valid option is 'scenario'")
            # One scenario per world (None: sampled), as SB3's set_options gives them.
            scenarios = parse_scenarios({"scenarios": [(o or {}).get("scenario") for o in self._options]}, self.sim)
        obs = self.sim.reset_worlds(range(self.num_envs), rngs=rngs, scenarios=scenarios)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        assert self._actions is not None  # VecEnv.step calls step_async first
        res = self.sim.step(self._actions)
        dones = res.terminated | res.truncated
        done_idx = np.flatnonzero(dones)
        infos: list[dict[str, Any]] = (
            [self.sim.info(i) for i in range(self.num_envs)] if self.full_info else [{} for _ in range(self.num_envs)]
        )
        obs = res.obs
        for i in done_idx:
            info = infos[i] if self.full_info else self.sim.info(i)
            info["terminal_observation"] = obs[i].copy()
            info["TimeLimit.truncated"] = bool(res.truncated[i] and not res.terminated[i])
            infos[i] = info
        if done_idx.size:
            obs[done_idx] = self.sim.reset_worlds(done_idx)
        return obs, res.reward.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def action_masks(self) -> np.ndarray:
        """(num_envs, 7) the actions allowed for MaskablePPO: those whose move touches no box (the lookahead's
        box-touch bits), hover always (:meth:`uavexp.sim.core.BatchSim.action_masks`)."""
        return self.sim.action_masks()
