"""A policy as worker processes receive it: an SB3 model as the bytes of its weights, predicting what the
original predicts; a baseline as itself; anything else refused in one line."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from uavexp.agents import ClimbCruisePolicy, RandomPolicy
from uavexp.agents.learned import make_model
from uavexp.agents.portable import AsItIs, SB3Weights, portable
from uavexp.config import AlgoConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.experiment.evaluate import run_episodes
from uavexp.sim.config import make_config

ALGOS = [
    AlgoConfig(name="ppo"),
    AlgoConfig(name="dqn"),
    AlgoConfig(name="maskable_ppo"),
    AlgoConfig(name="recurrent_ppo", policy="MlpLstmPolicy"),
]


@pytest.mark.parametrize("algo", ALGOS, ids=lambda a: a.name)
def test_an_sb3_model_travels_as_its_weights_and_flies_the_same_episodes(algo):
    if algo.name in ("maskable_ppo", "recurrent_ppo"):
        pytest.importorskip("sb3_contrib")
    config = make_config(max_steps=60)  # untrained: short episodes
    model = make_model(algo, UAVNavVecEnv(2, config=config), seed=0)
    ref = portable(model)
    assert isinstance(ref, SB3Weights) and ref.load() is model  # this process keeps the original
    copy = pickle.loads(pickle.dumps(ref)).build()  # what a worker builds
    assert type(copy) is type(model) and copy is not model
    obs = np.random.default_rng(0).uniform(-1, 1, (5, *model.observation_space.shape)).astype(np.float32)
    assert (copy.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]).all()
    seeds = range(3000, 3004)
    original = run_episodes(model, config, 5, seeds, batch_size=2)
    assert original.equals(run_episodes(copy, config, 5, seeds, batch_size=2))


def test_a_baseline_travels_as_itself_and_keeps_its_nature():
    config = make_config()
    ref = portable(ClimbCruisePolicy(config))
    assert isinstance(ref, AsItIs) and not ref.stochastic
    assert type(pickle.loads(pickle.dumps(ref)).build()).__name__ == "ClimbCruisePolicy"
    assert portable(RandomPolicy(1)).stochastic  # its draws keep it in one process
    assert portable(ref) is ref


def test_a_policy_that_does_not_pickle_is_refused_naming_it():
    class Local:
        def __init__(self) -> None:
            self.act = lambda obs: obs

    with pytest.raises(TypeError, match="the policy Local cannot be sent to a worker process"):
        portable(Local())
