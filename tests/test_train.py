"""Training setup: the worlds each training seed trains on."""

from __future__ import annotations

import numpy as np
import pytest

from uavexp.config import AlgoConfig, ExperimentConfig, TrainConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.train import make_train_env, new_model


@pytest.mark.parametrize("seed", [0, 1])
def test_training_world_i_of_seed_s_is_seeded_s_times_10000_plus_i_even_after_sb3_seeds_the_env(seed):
    cfg = ExperimentConfig(seed=seed, train=TrainConfig(n_envs=3), algo=AlgoConfig(kwargs={"n_steps": 8}))
    env = make_train_env(cfg)
    new_model(cfg, env)  # SB3 seeds the env with seed + i in there; the worlds must keep seed*10000 + i
    env.reset()
    targets = env.venv.sim.target.copy()
    for i in range(3):
        single = UAVNavVecEnv(1, config=cfg.sim())
        single.seed(seed * 10_000 + i)
        single.reset()
        assert np.array_equal(single.sim.target[0], targets[i])


def test_two_seeds_train_on_different_worlds():
    worlds = []
    for seed in (0, 1):
        cfg = ExperimentConfig(seed=seed, train=TrainConfig(n_envs=4), algo=AlgoConfig(kwargs={"n_steps": 8}))
        env = make_train_env(cfg)
        new_model(cfg, env)
        env.reset()
        worlds.append({tuple(t) for t in env.venv.sim.target.round(6)})
    assert not worlds[0] & worlds[1]
