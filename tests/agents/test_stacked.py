"""Seeds as a batch dimension: the stacked PPO update against SB3's own update of each model."""

from __future__ import annotations

import copy
from contextlib import contextmanager

import numpy as np
import pytest
import torch as th
from stable_baselines3 import PPO

from uavexp.agents.stacked import StackedOptimizer, check_stackable, learn_stacked, stacked_update
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.sim import make_config


def _collected(seeds, n_epochs=2, cls=PPO, **kwargs):
    """A model of ``cls`` per seed, each with one rollout collected on its own worlds."""
    models = []
    for s in seeds:
        env = UAVNavVecEnv(4, config=make_config(setting="map_free", n_obstacles=10))  # masks from the box bits
        settings = dict(n_steps=32, batch_size=48, n_epochs=n_epochs, policy_kwargs={"net_arch": [32, 32]})
        model = cls("MlpPolicy", env, seed=s, verbose=0, **{**settings, **kwargs})
        env.seed(1000 * s)
        total, callback = model._setup_learn(10**6, None)
        callback.on_training_start({}, {})
        model.collect_rollouts(env, callback, model.rollout_buffer, model.n_steps)
        model._update_current_progress_remaining(model.num_timesteps, total)
        models.append(model)
    return models


@contextmanager
def _permutations_from(rng):
    """SB3's rollout buffer draws its minibatch order from ``np.random.permutation``: from ``rng`` here."""
    before = np.random.permutation
    np.random.permutation = rng.permutation
    try:
        yield
    finally:
        np.random.permutation = before


def _maskable():
    from sb3_contrib import MaskablePPO

    return MaskablePPO


@pytest.mark.parametrize("cls", [lambda: PPO, _maskable], ids=["PPO", "MaskablePPO"])
def test_the_stacked_update_is_each_model_s_own_sb3_update_to_float_rounding(cls):
    models = _collected([0, 1, 2], cls=cls())
    for m in models:  # MaskablePPO: few moves touch a box in so short a rollout; mask out one untaken move each
        buffer = m.rollout_buffer
        if hasattr(buffer, "action_masks"):
            taken = buffer.actions.reshape(*buffer.action_masks.shape[:2]).astype(int)
            other = (taken + 1 + np.random.default_rng(7).integers(0, 6, taken.shape)) % 7
            np.put_along_axis(buffer.action_masks, other[..., None], 0.0, axis=-1)
    expected = []
    for k, m in enumerate(models):
        policy, optim = copy.deepcopy(m.policy.state_dict()), copy.deepcopy(m.policy.optimizer.state_dict())
        with _permutations_from(np.random.default_rng(50 + k)):
            m.train()  # SB3's update, its last minibatch of 32 samples short (128 = 2 x 48 + 32)
        expected.append(([p.detach().clone() for p in m.policy.parameters()], m.logger.name_to_value.copy()))
        m.policy.load_state_dict(policy)
        m.policy.optimizer.load_state_dict(optim)
        m._n_updates = 0
    before = [p.detach().clone() for p in models[0].policy.parameters()]
    stacked_update(models, [np.random.default_rng(50 + k) for k in range(3)], StackedOptimizer(models))
    for m, (params, logged) in zip(models, expected):
        assert m._n_updates == 2
        for got, want in zip(m.policy.parameters(), params):
            th.testing.assert_close(got.detach(), want, rtol=1e-4, atol=1e-6)
        for key in ("train/value_loss", "train/policy_gradient_loss", "train/approx_kl", "train/clip_fraction"):
            assert m.logger.name_to_value[key] == pytest.approx(logged[key], rel=1e-4, abs=1e-7)
    assert not all(th.equal(a, b.detach()) for a, b in zip(before, models[0].policy.parameters()))  # it moved
    # Each model's optimizer holds its moments: a model saved now resumes as if trained alone.
    state = models[1].policy.optimizer.state[next(models[1].policy.parameters())]
    assert int(state["step"]) == 2 * 3  # two epochs of three minibatches


def test_models_that_cannot_train_as_one_are_refused_naming_what_differs():
    a, b = _collected([0, 1]), _collected([2], n_epochs=3)
    with pytest.raises(ValueError, match="differ in n_epochs"):
        check_stackable([*a, *b])
    with pytest.raises(ValueError, match="neither clip_range_vf nor target_kl"):
        check_stackable(_collected([0], target_kl=0.01))
    with pytest.raises(ValueError, match="of one class, not PPO and MaskablePPO"):
        check_stackable([*a, *_collected([3], cls=_maskable())])


def test_stacked_training_runs_its_models_to_the_step_budget_with_their_own_callbacks():
    from stable_baselines3.common.callbacks import BaseCallback

    class Count(BaseCallback):
        def _on_step(self) -> bool:
            return True

    models = [PPO("MlpPolicy", UAVNavVecEnv(4, n_obstacles=0), n_steps=16, batch_size=32, seed=s) for s in (0, 1)]
    counts = [Count(), Count()]
    learn_stacked(models, total_timesteps=128, callbacks=counts)
    assert [m.num_timesteps for m in models] == [128, 128]
    assert [c.n_calls for c in counts] == [128 // 4, 128 // 4]  # one call per vector step of each model
    a, b = (next(iter(m.policy.parameters())) for m in models)
    assert not th.equal(a, b)  # two seeds, two models
