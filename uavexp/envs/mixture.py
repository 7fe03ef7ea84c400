"""A training batch that mixes world families: the ``num_envs`` worlds dealt among them by weight.

``train.worlds`` (e.g. ``{urban5: 1, grid_city: 1, dynamic: 1}``) names world presets and their weights. Each
family gets a share of the batch's worlds in proportion to its weight (largest remainders, at least one
world each), is stepped as its own :class:`~uavexp.envs.sb3.UAVNavVecEnv`, and every family's worlds are
sensed alike (:func:`uavexp.sim.config.family_world`), so one policy acts on all of them. The weights set
the share of the batch, not of episodes: a family whose episodes are shorter contributes more episodes.
World slot ``i`` of the batch keeps its family for the whole training, and its seed is ``seed + i`` as in a
single-family batch.

Example:
    >>> import numpy as np
    >>> from uavexp.sim import make_config
    >>> venv = MixtureVecEnv(8, {"urban5": 1.0, "grid_city": 1.0, "dynamic": 2.0}, make_config(setting="map_free"))
    >>> venv.families
    ['urban5', 'urban5', 'grid_city', 'grid_city', 'dynamic', 'dynamic', 'dynamic', 'dynamic']
    >>> venv.seed(0)[:3]
    [0, 1, 2]
    >>> obs = venv.reset()
    >>> obs.shape == (8, *venv.observation_space.shape)
    True
    >>> obs, rewards, dones, infos = venv.step(np.full(8, 6))
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from uavexp.envs.sb3 import BatchVecEnv, UAVNavVecEnv
from uavexp.sim.config import SimConfig, family_world, invalid


def deal(num_envs: int, weights: Mapping[str, float]) -> list[int]:
    """Worlds per family: proportional to ``weights`` by largest remainders, at least one each.

    >>> deal(64, {"a": 1, "b": 1, "c": 1})
    [22, 21, 21]
    """
    names = list(weights)
    if num_envs < len(names):
        invalid("train.n_envs", num_envs, f"must be at least the {len(names)} families of train.worlds")
    total = float(sum(weights.values()))
    spare = num_envs - len(names)  # one world each first, the rest by weight
    exact = [spare * weights[n] / total for n in names]
    counts = [1 + int(x) for x in exact]
    for k in sorted(range(len(names)), key=lambda k: (-(exact[k] - int(exact[k])), k))[: num_envs - sum(counts)]:
        counts[k] += 1
    return counts


class MixtureVecEnv(BatchVecEnv):
    """``num_envs`` worlds of the families of ``weights`` (world preset -> weight), stepped family by family."""

    def __init__(self, num_envs: int, weights: Mapping[str, float], config: SimConfig, full_info: bool = False):
        counts = deal(num_envs, weights)
        self.envs = [
            UAVNavVecEnv(
                k, config=dataclasses.replace(config, world=family_world(name, config.world)), full_info=full_info
            )
            for name, k in zip(weights, counts)
        ]
        self.families = [name for name, k in zip(weights, counts) for _ in range(k)]
        first = self.envs[0]
        for name, env in zip(weights, self.envs):
            if env.observation_space != first.observation_space:
                raise ValueError(f"invalid train.worlds: {name}'s observation differs from {next(iter(weights))}'s")
        self.config = config
        self.bounds = np.cumsum([0, *counts])
        self.render_mode = None
        super().__init__(num_envs, first.observation_space, first.action_space)

    def _parts(self, rows: np.ndarray) -> list[np.ndarray]:
        return [rows[a:b] for a, b in zip(self.bounds[:-1], self.bounds[1:])]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        out: list[int | None] = []
        for env, start in zip(self.envs, self.bounds[:-1]):
            out.extend(env.seed(None if seed is None else seed + int(start)))
        return out

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        rows: list[dict] = options if isinstance(options, list) else [options or {}] * self.num_envs
        for env, (a, b) in zip(self.envs, zip(self.bounds[:-1], self.bounds[1:])):
            env.set_options(rows[a:b])

    def reset(self) -> np.ndarray:
        return np.concatenate([env.reset() for env in self.envs])

    def step_async(self, actions: np.ndarray) -> None:
        for env, part in zip(self.envs, self._parts(np.asarray(actions))):
            env.step_async(part)

    def step_wait(self):
        results = [env.step_wait() for env in self.envs]
        obs = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return obs, rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def action_masks(self) -> np.ndarray:
        """(num_envs, 7) each family's :meth:`UAVNavVecEnv.action_masks`, in the batch's order."""
        return np.concatenate([env.action_masks() for env in self.envs])
