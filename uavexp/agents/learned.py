"""SB3 algorithms from the ``algo`` config, and loading saved models safely.

SB3 model zips contain pickles: load them only from sources you trust.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from uavexp.config import AlgoConfig, algo_class


def make_model(cfg: AlgoConfig, env: VecEnv, seed: int, device: str = "cpu") -> BaseAlgorithm:
    """A fresh SB3 model; ``cfg.kwargs`` go to its constructor (SB3 defaults otherwise)."""
    kwargs: dict[str, Any] = dict(cfg.kwargs)
    return algo_class(cfg.name)(cfg.policy, env, seed=seed, device=device, verbose=0, **kwargs)


def load_model(
    path: str | Path,
    env: VecEnv | None = None,
    algo: str | None = None,
    device: str = "cpu",
    observation_space: Any = None,
) -> BaseAlgorithm:
    """Load an SB3 zip; a clear ValueError if it is missing, corrupt, or made for another observation space.

    ``env`` is attached to the model (to train on; it must have as many envs as the model had);
    ``observation_space`` is only checked against.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"invalid model={str(path)!r}: no such file")
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError) as e:
        raise ValueError(f"invalid model={str(path)!r}: not a readable SB3 zip ({e})") from None
    if bad is not None or "data" not in names:
        raise ValueError(f"invalid model={str(path)!r}: corrupt or not an SB3 model zip")
    candidates = [algo] if algo else ["ppo", "a2c", "dqn"]
    errors = []
    for name in candidates:
        try:
            model = algo_class(name).load(path, device=device)
            break
        except Exception as e:  # SB3 raises many kinds on a mismatched class or a damaged file
            errors.append(f"{name}: {type(e).__name__}")
    else:
        raise ValueError(
            f"invalid model={str(path)!r}: cannot be loaded as {', '.join(candidates)} ({'; '.join(errors)})"
        )
    space = observation_space if observation_space is not None else (env.observation_space if env else None)
    if space is not None and model.observation_space.shape != space.shape:
        raise ValueError(
            f"invalid model={str(path)!r}: trained for observations of shape {model.observation_space.shape}, "
            f"but the env gives {space.shape} (check world.observation)"
        )
    if env is not None:
        model.set_env(env)
    return model
