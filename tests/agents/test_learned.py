"""Loading models: clear errors before evaluation for missing, corrupt, truncated or mismatched zips."""

from __future__ import annotations

import pytest
from runner_helpers import run_cli, uri_of

from uavexp.agents.learned import load_model, make_model
from uavexp.config import AlgoConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.sim.config import make_config


@pytest.fixture(scope="module")
def model_zip(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.zip"
    make_model(AlgoConfig(name="ppo", kwargs={"n_steps": 64}), UAVNavVecEnv(2, observation="extended"), seed=0).save(
        path
    )
    return path


def test_a_good_model_loads_and_predicts(model_zip):
    env = UAVNavVecEnv(2, observation="extended")
    model = load_model(model_zip, env=env, algo="ppo")
    env.seed(0)
    action, _ = model.predict(env.reset(), deterministic=True)
    assert action.shape == (2,)


def test_missing_corrupt_and_truncated_zips_are_value_errors(model_zip, tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_model(tmp_path / "absent.zip")
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"not a zip at all" * 100)
    with pytest.raises(ValueError, match="not a readable SB3 zip"):
        load_model(garbage)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(model_zip.read_bytes()[: model_zip.stat().st_size // 2])
    with pytest.raises(ValueError, match="invalid model="):
        load_model(truncated)


def test_a_model_for_another_observation_space_is_refused(model_zip):
    with pytest.raises(ValueError, match=r"shape \(28,\).*\(25,\)"):
        load_model(model_zip, env=UAVNavVecEnv(2), algo="ppo")
    with pytest.raises(ValueError, match=r"shape \(28,\).*\(25,\)"):
        load_model(model_zip, observation_space=UAVNavVecEnv(1).observation_space)


@pytest.mark.e2e
def test_eval_of_a_corrupt_model_exits_2_with_one_line_and_no_run(tmp_path):
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"\x00" * 1000)
    proc = run_cli("uavexp-eval", [f"model={bad}", f"tracking.uri={uri_of(tmp_path, fresh=True)}"], tmp_path)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "invalid model=" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()


@pytest.mark.e2e
def test_eval_of_a_model_for_another_observation_refuses_before_running(model_zip, tmp_path):
    args = [f"model={model_zip}", "world.observation=default", f"tracking.uri={uri_of(tmp_path, fresh=True)}"]
    proc = run_cli("uavexp-eval", args, tmp_path)
    assert proc.returncode == 2 and "(28,)" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()


# ------------------------------------------------------------------ fast paths: the same numbers as SB3's
def _policy_params(model):
    return [p.detach().clone() for p in model.policy.parameters()]


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"policy_kwargs": {"net_arch": [128, 128]}}, {"policy_kwargs": {"net_arch": [32], "activation_fn": "relu"}}],
    ids=["default", "128x128", "relu"],
)
def test_the_deterministic_actor_gives_the_actions_of_predict(kwargs):
    import numpy as np
    import torch

    from uavexp.agents.learned import deterministic_actor

    if kwargs.get("policy_kwargs", {}).get("activation_fn") == "relu":
        kwargs = {"policy_kwargs": {"net_arch": [32], "activation_fn": torch.nn.ReLU}}
    env = UAVNavVecEnv(2, observation="lookahead")
    model = make_model(AlgoConfig(name="ppo", kwargs={"n_steps": 16, **kwargs}), env, seed=0)
    actor = deterministic_actor(model)
    assert actor is not None
    rng = np.random.default_rng(0)
    for b in (1, 7, 500):
        # Wide logits make near-ties between actions likely: the normalisation and softmax must match too.
        obs = (rng.normal(size=(b, env.observation_space.shape[0])) * 50).astype(np.float32)
        expected, _ = model.predict(obs, deterministic=True)
        assert np.array_equal(actor(obs), expected)


def test_the_deterministic_actor_is_none_where_predict_could_differ():
    from uavexp.agents.learned import deterministic_actor

    assert deterministic_actor(make_model(AlgoConfig(name="dqn"), UAVNavVecEnv(1), seed=0)) is None
    assert deterministic_actor(object()) is None


@pytest.mark.e2e
@pytest.mark.parametrize("algo", ["ppo", "a2c"])
def test_the_fast_rollouts_update_buffer_and_optimizer_train_bit_for_bit_as_sb3(algo):
    import torch

    from uavexp.agents.registry import algo_class

    def trained(make):
        model = make()  # seeds torch's global generator, which learn() then draws from: build and train in turn
        model.env.seed(0)
        model.learn(4 * 32 * 3)
        return model

    kwargs = {"n_steps": 32, "seed": 3, "device": "cpu", "verbose": 0}
    reference = trained(lambda: algo_class(algo)("MlpPolicy", UAVNavVecEnv(4, observation="lookahead"), **kwargs))
    fast = trained(
        lambda: make_model(AlgoConfig(name=algo, kwargs={"n_steps": 32}), UAVNavVecEnv(4, observation="lookahead"), 3)
    )
    assert type(fast.policy).__name__ == "FastRolloutPolicy" and type(reference.policy).__name__ == "ActorCriticPolicy"
    assert all(g["foreach"] for g in fast.policy.optimizer.param_groups)
    assert type(fast.rollout_buffer).__name__ == "FastRolloutBuffer"
    assert all(torch.equal(a, b) for a, b in zip(_policy_params(reference), _policy_params(fast)))


def _recurrent(kwargs):
    return AlgoConfig(name="recurrent_ppo", policy="MlpLstmPolicy", kwargs=kwargs)


@pytest.mark.e2e
def test_the_recurrent_update_runs_whole_sequences_and_trains_as_sb3_contrib_to_rounding():
    """The forward passes are the same to float rounding (the doctest of uavexp.agents.recurrent); the gradients of
    the weights sum the time steps in another order, so the trained weights agree to float rounding."""
    import torch
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    from uavexp.agents.recurrent import SequenceLstmPolicy
    from uavexp.agents.registry import algo_class

    calls = {"whole": 0}
    lstm_forward = torch.nn.LSTM.forward

    def counting(self, x, *args, **kwargs):  # counts the LSTM's calls on sequences longer than one step
        calls["whole"] += x.dim() == 3 and x.shape[0] > 1
        return lstm_forward(self, x, *args, **kwargs)

    def trained(make):
        model = make()
        model.env.seed(0)
        model.learn(4 * 64 * 3)
        return model

    kwargs = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "policy_kwargs": {"lstm_hidden_size": 16}}
    cfg = make_config(n_obstacles=10, observation="lookahead")  # a random policy collides soon: episodes end

    def sb3_contrib_model():
        return algo_class("recurrent_ppo")("MlpLstmPolicy", UAVNavVecEnv(4, config=cfg), seed=3, **kwargs)

    reference = trained(sb3_contrib_model)
    torch.nn.LSTM.forward = counting
    try:
        fast = trained(lambda: make_model(_recurrent(kwargs), UAVNavVecEnv(4, config=cfg), 3))
    finally:
        torch.nn.LSTM.forward = lstm_forward
    assert type(fast.policy) is SequenceLstmPolicy and type(reference.policy) is RecurrentActorCriticPolicy
    assert all(g["fused"] for g in fast.policy.optimizer.param_groups)  # torch's fused Adam step: to rounding too
    assert fast.policy_class is RecurrentActorCriticPolicy  # what a saved model names
    assert fast.rollout_buffer.episode_starts[1:].any()  # episodes began inside the rollouts
    assert calls["whole"] > 0
    initial = _policy_params(sb3_contrib_model())
    for a, b in zip(_policy_params(reference), _policy_params(fast)):
        torch.testing.assert_close(b, a, rtol=0, atol=1e-6)
    assert max(float((a - b).abs().max()) for a, b in zip(initial, _policy_params(reference))) > 1e-3


@pytest.mark.e2e
def test_evaluation_with_the_deterministic_actor_equals_evaluation_with_predict():
    from uavexp.experiment.evaluate import run_episodes
    from uavexp.sim import make_config

    cfg = make_config(observation="lookahead", selector={"metric": "planner"})
    model = make_model(AlgoConfig(name="ppo", kwargs={"n_steps": 16}), UAVNavVecEnv(2, config=cfg), seed=1)

    class PredictOnly:  # no fast path: SB3's predict on every slot
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return model.predict(obs, deterministic=deterministic)

    seeds = range(5_000, 5_030)
    fast = run_episodes(model, cfg, 5, seeds, batch_size=8)
    slow = run_episodes(PredictOnly(), cfg, 5, seeds, batch_size=8)
    assert fast.equals(slow)


def test_a_copied_fast_policy_acts_with_its_own_weights():
    import copy

    import torch

    model = make_model(AlgoConfig(name="ppo", kwargs={"n_steps": 16}), UAVNavVecEnv(2, observation="lookahead"), seed=0)
    twin = copy.deepcopy(model.policy)
    with torch.no_grad():
        for p in twin.parameters():
            p.mul_(-0.5)
    obs = torch.as_tensor(UAVNavVecEnv(8, observation="lookahead").reset())
    for net in (model.policy, twin):
        torch.manual_seed(0)
        with torch.no_grad():
            fast = net(obs)
        torch.manual_seed(0)
        with torch.no_grad():
            ref = super(type(net), net).forward(obs)
        assert all(torch.equal(a, b) for a, b in zip(fast, ref))


def test_the_fast_evaluate_actions_gives_sb3s_values_and_gradients():
    import numpy as np
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    model = make_model(AlgoConfig(name="ppo", kwargs={"n_steps": 16}), UAVNavVecEnv(2, observation="lookahead"), 0)
    net = model.policy
    rng = np.random.default_rng(1)
    obs = torch.as_tensor((rng.normal(size=(64, net.observation_space.shape[0])) * 20).astype(np.float32))
    actions = torch.as_tensor(rng.integers(0, net.action_space.n, size=64))
    results = []
    for evaluate_actions in (type(net).evaluate_actions, ActorCriticPolicy.evaluate_actions):
        net.zero_grad(set_to_none=True)
        values, log_prob, entropy = evaluate_actions(net, obs, actions)
        (values.sum() + log_prob.sum() - 0.3 * entropy.sum()).backward()
        results.append([values, log_prob, entropy] + [p.grad.clone() for p in net.parameters()])
    fast, reference = results
    assert type(net).evaluate_actions is not ActorCriticPolicy.evaluate_actions
    assert all(torch.equal(a, b) for a, b in zip(fast, reference))


@pytest.mark.e2e
def test_loading_for_inference_gives_the_weights_and_predictions_of_sb3s_load(model_zip, tmp_path):
    import subprocess
    import sys

    import numpy as np
    import torch

    full = load_model(model_zip)
    light = load_model(model_zip, inference=True)
    assert type(light) is type(full) and light.observation_space == full.observation_space
    assert all(torch.equal(a, b) for a, b in zip(_policy_params(full), _policy_params(light)))
    obs = np.random.default_rng(0).normal(size=(32, full.observation_space.shape[0])).astype(np.float32)
    assert np.array_equal(light.predict(obs, deterministic=True)[0], full.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="cannot be loaded as dqn"):
        load_model(model_zip, algo="dqn", inference=True)
    with pytest.raises(RuntimeError, match="inference=True"):
        light.save(tmp_path / "again.zip")
    # Without an optimizer nothing imports torch._dynamo (1.9 s of an evaluation's start).
    code = f"import sys; from uavexp.agents.learned import load_model; load_model({str(model_zip)!r}, inference=True); "
    code += "print('torch._dynamo' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"
