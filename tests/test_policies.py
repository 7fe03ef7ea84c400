"""The shipped policies: each loads, builds the env it expects for any obstacle count, and flies; the
``paper_inputs`` one decides when to charge without the map, and the ``generalist`` flies every family without
it."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from runner_helpers import uri_of

import uavexp
from uavexp.config import ExperimentConfig
from uavexp.policies import env_kwargs_of, load_policy
from uavexp.sim.config import RewardConfig, WorldConfig


@pytest.fixture(scope="module", params=["default", "generalist", "paper_inputs"])
def policy(request):
    return uavexp.load_policy(request.param)


def test_the_shipped_policies_are_listed():
    assert uavexp.policies.available() == ["default", "generalist", "paper_inputs"]
    assert load_policy("paper_inputs").env_kwargs["selector"]["metric"] == "reach"
    # The default reads the map twice: its charge decision (the planner) and its moves (the guided block).
    assert load_policy().config.selector.metric == "planner"
    assert load_policy().config.world.observation == "guided"
    assert load_policy("paper_inputs").config.world.observation == "lookahead"  # what it senses, no map
    # The generalist: MaskablePPO on the mixture of the families, its own track as memory, no map either.
    generalist = load_policy("generalist")
    assert generalist.masked and generalist.config.selector.metric == "reach"
    assert generalist.config.world.observation == "memory" and len(generalist.config.train.worlds) == 8
    on_test_worlds = {t["world"] for t in generalist.info["tests"] if t["eval_seed"] == generalist.info["eval_seed"]}
    assert on_test_worlds == set(generalist.config.train.worlds) - {"urban5"}  # its own world's is "completion"


def test_the_default_env_needs_no_kwargs_and_a_changed_one_gets_only_its_changes():
    assert env_kwargs_of(ExperimentConfig(reward=RewardConfig())) == {}
    changed = ExperimentConfig(reward=RewardConfig(), world=WorldConfig(n_obstacles=9, observation="extended"))
    assert env_kwargs_of(changed) == {"observation": "extended"}  # n_obstacles is the caller's


def test_an_unknown_policy_names_the_shipped_ones():
    with pytest.raises(ValueError, match=r"invalid policy name 'nope'.*default"):
        load_policy("nope")


@pytest.mark.parametrize("n_obstacles", [0, 5, 10, 20])
def test_env_kwargs_build_the_env_the_policy_expects(policy, n_obstacles):
    env = gym.make("uavexp/UAVNav-v0", **{**policy.env_kwargs, "n_obstacles": n_obstacles})
    assert env.unwrapped.config.world.n_obstacles == n_obstacles
    assert env.observation_space == policy.model.observation_space
    obs, _ = env.reset(seed=n_obstacles)
    action, state = policy.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action)) and state is None


@pytest.mark.parametrize(
    "scenario",
    [
        # open sky, full battery: straight to the target
        {"start": [200, 200, 50], "target": [500, 350, 60], "charging_station": [900, 900, 50], "obstacles": [],
         "battery": 1.0},
        # low battery: the charging station first, then the target
        {"start": [200, 200, 50], "target": [800, 800, 60], "charging_station": [300, 250, 40], "obstacles": [],
         "battery": 0.1},
    ],
    ids=["direct", "charge-first"],
)  # fmt: skip
def test_the_shipped_policy_completes_easy_scenarios(policy, scenario, monkeypatch):
    if policy.config.selector.metric != "planner":  # paper_inputs and the generalist: their env must not read the map
        import uavexp.sim.planner as planner
        import uavexp.sim.selector as selector

        def refuse(*args, **kwargs):
            raise AssertionError("a map-free env asked for the map")

        monkeypatch.setattr(planner.Grid, "__init__", refuse)
        monkeypatch.setattr(selector, "plan_task", refuse)
        monkeypatch.setattr(selector.TaskSelector, "rule", refuse)  # eq. 9's line of sight neither
    env = gym.make("uavexp/UAVNav-v0", **policy.env_kwargs)
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    for _ in range(env.unwrapped.sim.max_steps):
        action, _ = policy.predict(obs, deterministic=True, action_masks=env.unwrapped.action_masks())
        obs, _, terminated, truncated, info = env.step(int(action))
        if terminated or truncated:
            break
    assert info["outcome"] == "success"
    assert info["charges"] == (1 if scenario["battery"] < 0.5 else 0)
    assert np.isfinite(info["energy_used_j"])


def test_the_shipped_policy_records_where_it_came_from(policy):
    assert {"run_id", "command", "completion"} <= set(policy.info)


@pytest.fixture(scope="module")
def default_policy():
    return uavexp.load_policy()


@pytest.mark.e2e
def test_uavexp_eval_without_a_model_evaluates_the_shipped_policy_in_its_env(default_policy, tmp_path):
    from mlflow import MlflowClient

    from uavexp import api
    from uavexp.experiment.evaluate import evaluate

    uri = uri_of(tmp_path)
    df = api.evaluate(**{"eval.episodes": 3, "tracking.uri": uri, "world.observation": "default"}, out_dir=tmp_path)
    # The command's world.observation is replaced by the one the policy was trained with.
    run = MlflowClient(uri).get_run(df.attrs["run_id"])
    assert run.info.run_name == "eval-shipped-s0" and run.data.params["world.observation"] == "guided"
    direct = evaluate(default_policy.model, default_policy.config.sim(), [0, 5, 10], 3, 1_000_000)
    assert df.drop(columns=[c for c in df.columns if c not in direct.columns]).equals(direct)


#: The shipped policy's records on the paper's protocol, its first 300 episodes per obstacle count (3 x 300
#: from seed 1000000; the whole 3 x 1000 take 14 s with the guided policy's searches): each episode's outcome,
#: steps, charges, path length and energy, as ``evaluate`` wrote them on an AMD EPYC (AVX2), 2026-12-18 (their
#: sha256 there, 108aa53e..., differs from the Intel Xeon's, 2932126c..., where the policy was shipped: the
#: float kernels differ in the last bits). A change of the simulation, the observation or the evaluation moves
#: many episodes; another CPU's float kernels may move a rare near-tie, so up to 1% of the episodes may differ.
SHIPPED_RECORDS = Path(__file__).resolve().parent / "data" / "shipped_records.csv"
#: The share of episodes whose outcome, steps and charges may differ from the recorded ones on another CPU.
SHIPPED_TOLERANCE = 0.01


@pytest.mark.e2e
def test_the_shipped_policy_s_evaluation_records_are_the_recorded_ones(default_policy):
    import hashlib

    import pandas as pd

    from uavexp.experiment.evaluate import evaluate

    records = evaluate(default_policy.model, default_policy.config.sim(), [0, 5, 10], 300, 1_000_000)
    recorded = pd.read_csv(SHIPPED_RECORDS)
    assert len(records) == len(recorded) == 900
    assert records["episode_seed"].tolist() == recorded["episode_seed"].tolist()
    same = (records[["outcome", "steps", "charges"]] == recorded[["outcome", "steps", "charges"]]).all(axis=1)
    assert same.mean() >= 1 - SHIPPED_TOLERANCE, recorded[~same].head(10)
    for column in ("path_length_m", "energy_used_j"):  # the episodes that flew the same way, the same figures
        np.testing.assert_allclose(records.loc[same, column], recorded.loc[same, column], rtol=1e-6, atol=1e-3)
    # On this machine the records are byte-identical whatever the batching (the digest before = after).
    again = evaluate(default_policy.model, default_policy.config.sim(), [0, 5, 10], 300, 1_000_000, batch_size=97)
    digest = hashlib.sha256
    assert digest(again.to_csv(index=False).encode()).digest() == digest(records.to_csv(index=False).encode()).digest()
