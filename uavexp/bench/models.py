"""The vectorised envs and PPO models the benchmarks build from a recipe.

Shared by ``uavexp-bench train``, ``uavexp-bench eval``, ``uavexp-bench profile`` and
``uavexp-bench time-to-target``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from stable_baselines3.common.vec_env import VecMonitor

from uavexp.envs import ENV_ID


def train_makers(cfg: Any) -> dict[str, Callable[[], Any]]:
    """The two vectorised training envs of ``bench_train``, by name: DummyVecEnv of single envs, batched VecEnv."""
    from stable_baselines3.common.env_util import make_vec_env

    from uavexp.envs.sb3 import UAVNavVecEnv

    n = cfg.train.n_envs
    return {
        f"DummyVecEnv of {n} single envs": lambda: make_vec_env(
            ENV_ID, n_envs=n, seed=0, env_kwargs={"config": cfg.sim()}
        ),
        f"batched UAVNavVecEnv of {n}": lambda: VecMonitor(UAVNavVecEnv(n, config=cfg.sim())),
    }


def warm_model(cfg: Any, env: Any, fast: bool = True) -> Any:
    """A fresh recipe model on ``env`` (uavexp's, or SB3's as it is) after one warm-up rollout and update."""
    from uavexp.agents.learned import make_model

    model = make_model(cfg.algo, env, seed=0, fast=fast)
    model.learn(cfg.algo.kwargs.get("n_steps", 2048) * env.num_envs)
    return model


def eval_setup(cfg: Any) -> tuple[Any, Any]:
    """The recipe's sim config and an untrained recipe model, as ``bench_eval`` evaluates it."""
    from uavexp.agents.learned import make_model
    from uavexp.envs.sb3 import UAVNavVecEnv

    sim_cfg = cfg.sim()
    return sim_cfg, make_model(cfg.algo, UAVNavVecEnv(1, config=sim_cfg), seed=0)
