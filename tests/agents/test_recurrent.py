"""RecurrentPPO's faster update (uavexp.agents.recurrent): the same minibatches as sb3-contrib's buffer, the same
values, log-probabilities and entropies on the real steps, nothing but zeros at the padded ones."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from uavexp.agents.learned import make_model
from uavexp.config import AlgoConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.sim.config import make_config


@pytest.fixture(scope="module")
def model():
    """A RecurrentPPO model after two rollouts whose episodes end inside them (a random policy collides soon)."""
    cfg = make_config(n_obstacles=10, observation="lookahead")
    kwargs = {"n_steps": 64, "batch_size": 96, "n_epochs": 1, "policy_kwargs": {"lstm_hidden_size": 8}}
    algo = AlgoConfig(name="recurrent_ppo", policy="MlpLstmPolicy", kwargs=kwargs)
    model = make_model(algo, UAVNavVecEnv(8, config=cfg), 5)
    model.env.seed(0)
    model.learn(4 * 8 * 64)
    assert model.rollout_buffer.episode_starts.any()  # episodes began inside the rollout
    return model


def _minibatches(model, cls):
    """Every minibatch of the model's last rollout as ``cls`` makes it, for the same random split."""
    from uavexp.agents.recurrent import PackedRolloutBuffer

    buffer = model.rollout_buffer
    state = np.random.get_state()
    buffer.__class__ = cls
    try:
        return list(buffer.get(96))
    finally:
        buffer.__class__ = PackedRolloutBuffer
        np.random.set_state(state)


def test_the_packed_buffer_builds_sb3_contrib_s_minibatches_and_marks_the_padding(model):
    from sb3_contrib.common.recurrent.buffers import RecurrentRolloutBuffer

    from uavexp.agents.recurrent import PAD, PackedRolloutBuffer

    packed = _minibatches(model, PackedRolloutBuffer)
    stock = _minibatches(model, RecurrentRolloutBuffer)
    assert len(packed) == len(stock) > 1
    padded = 0
    for ours, theirs in zip(packed, stock):
        real = theirs.mask > 0
        padded += int((~real).sum())
        for field in ("observations", "actions", "old_values", "old_log_prob", "advantages", "returns", "mask"):
            assert torch.equal(getattr(ours, field), getattr(theirs, field)), field
        for a, b in zip(ours.lstm_states.pi + ours.lstm_states.vf, theirs.lstm_states.pi + theirs.lstm_states.vf):
            assert torch.equal(a, b)
        assert torch.equal(ours.episode_starts[real], theirs.episode_starts[real])
        assert bool((ours.episode_starts[~real] == PAD).all())
    assert padded > 0  # the test saw padding


def test_the_update_s_outputs_are_sb3_contrib_s_on_the_real_steps_and_zero_on_the_padding(model):
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    from uavexp.agents.recurrent import PackedRolloutBuffer, SequenceLstmPolicy

    assert type(model.policy) is SequenceLstmPolicy and type(model.rollout_buffer) is PackedRolloutBuffer
    batch = _minibatches(model, PackedRolloutBuffer)[0]
    actions = batch.actions.long().flatten()
    real = batch.mask > 0
    assert not bool(real.all())
    ours = model.policy.evaluate_actions(batch.observations, actions, batch.lstm_states, batch.episode_starts)
    reference = RecurrentActorCriticPolicy.evaluate_actions(
        model.policy, batch.observations, actions, batch.lstm_states, batch.episode_starts.clamp(min=0.0)
    )
    for a, b in zip(ours, reference):
        a, b = a.flatten(), b.flatten()
        torch.testing.assert_close(a[real], b[real], rtol=0, atol=1e-6)
        assert bool((a[~real] == 0).all())
    loss = sum(out.flatten()[real].sum() for out in ours)
    loss.backward()  # the gradient reaches the LSTMs through the real steps
    assert model.policy.lstm_actor.weight_hh_l0.grad.abs().sum() > 0
