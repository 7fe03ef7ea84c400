"""The policy shipped inside the package, and how a training run becomes one.

A shipped policy is three files in this folder: ``NAME.zip`` (the SB3 model),
``NAME.yaml`` (the training run's resolved config: the env it was trained for)
and ``NAME.json`` (where it came from: run id, command, measured results).

Example:
    >>> import gymnasium as gym
    >>> import uavexp
    >>> policy = uavexp.load_policy()
    >>> env = gym.make("uavexp/UAVNav-v0", **{**policy.env_kwargs, "n_obstacles": 5})
    >>> obs, info = env.reset(seed=0)
    >>> action, state = policy.predict(obs, deterministic=True)
    >>> env.action_space.contains(int(action))
    True
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavexp.config import ExperimentConfig, load_typed
from uavexp.sim.config import SIM_GROUPS, SimConfig, WorldConfig

HERE = Path(__file__).resolve().parent
DEFAULT = "default"


def env_kwargs_of(cfg: ExperimentConfig) -> dict[str, Any]:
    """Keyword arguments of ``gym.make("uavexp/UAVNav-v0", ...)`` for the env of ``cfg`` (empty: the default env).

    World settings that differ from the defaults are given flat (so that a
    later ``n_obstacles`` wins), the other groups whole where they differ.
    """
    defaults = SimConfig()
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(WorldConfig):
        value = getattr(cfg.world, f.name)
        if f.name != "n_obstacles" and value != getattr(defaults.world, f.name):
            kwargs[f.name] = value
    for group in (g for g in SIM_GROUPS if g != "world"):  # the world's fields are given flat, above
        value = getattr(cfg, group)
        if value != getattr(defaults, group):
            kwargs[group] = dataclasses.asdict(value)
    return kwargs


@dataclass
class ShippedPolicy:
    """An SB3 model with the env it expects: ``predict`` as SB3's, ``env_kwargs`` for ``gym.make``."""

    model: Any
    config: ExperimentConfig
    env_kwargs: dict[str, Any]
    info: dict[str, Any]

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict``; ``action_masks`` (the env's ``action_masks()``) reach a masked model (MaskablePPO's)
        and are ignored by the others."""
        kwargs = {"action_masks": action_masks} if action_masks is not None and self.masked else {}
        return self.model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic, **kwargs
        )

    @functools.cached_property
    def masked(self) -> bool:
        """Whether the model takes action masks (MaskablePPO): then give ``predict`` the env's ``action_masks()``."""
        return "action_masks" in inspect.signature(self.model.predict).parameters


def paths(name: str = DEFAULT) -> tuple[Path, Path, Path]:
    """The model zip, config and info files of shipped policy ``name``."""
    return HERE / f"{name}.zip", HERE / f"{name}.yaml", HERE / f"{name}.json"


def available() -> list[str]:
    return sorted(p.stem for p in HERE.glob("*.zip"))


def load_policy(name: str = DEFAULT) -> ShippedPolicy:
    """Load shipped policy ``name``; ValueError naming the valid ones if there is no such policy.

    Its model is for predictions (loaded without an optimizer, ``load_model(..., inference=True)``); to train
    it further, load its zip (``paths(name)[0]``) with :func:`uavexp.agents.learned.load_model` and an env.
    """
    from uavexp.agents.learned import load_model
    from uavexp.envs.sb3 import UAVNavVecEnv

    model_path, config_path, info_path = paths(name)
    if not model_path.is_file() or not config_path.is_file():
        raise ValueError(f"invalid policy name {name!r}: shipped policies are {', '.join(available()) or 'none'}")
    cfg = load_typed(config_path)
    space = UAVNavVecEnv(1, config=cfg.sim()).observation_space
    model = load_model(model_path, algo=cfg.algo.name, observation_space=space, inference=True)
    info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    return ShippedPolicy(model=model, config=cfg, env_kwargs=env_kwargs_of(cfg), info=info)


def ship(model_zip: str | Path, config_yaml: str | Path, info: dict[str, Any], name: str = DEFAULT) -> Path:
    """Copy a trained model and its run's config into the package as shipped policy ``name``."""
    model_path, config_path, info_path = paths(name)
    load_typed(config_yaml)  # a config that does not check is not shipped
    shutil.copyfile(model_zip, model_path)
    shutil.copyfile(config_yaml, config_path)
    info_path.write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
    return model_path
