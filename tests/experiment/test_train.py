"""Training setup: the worlds each training seed trains on."""

from __future__ import annotations

import numpy as np
import pytest

from uavexp.config import AlgoConfig, ExperimentConfig, TrainConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.experiment.train import make_train_env, new_model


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


@pytest.mark.e2e
def test_without_a_terminal_training_prints_one_line_every_log_every_steps(tmp_path):
    """A log file gets a compact line per ``train.log_every`` env steps, not SB3's table of every rollout."""
    from runner_helpers import QUICK, run_cli, uri_of

    args = [
        *QUICK,
        "train.timesteps=4096",
        "train.log_every=1024",
        "render.episodes=0",
        f"tracking.uri={uri_of(tmp_path)}",
    ]
    proc = run_cli("uavexp-train", args, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.startswith("train ")]
    assert [line.split()[1] for line in lines] == ["1,024/4,096", "2,048/4,096", "3,072/4,096", "4,096/4,096"]
    assert all("steps/s" in line and "ep_rew_mean" in line for line in lines)
    assert "rollout/" not in proc.stdout and "time/" not in proc.stdout  # no SB3 table


@pytest.mark.e2e
def test_a_warm_start_is_logged_and_its_steps_count_in_the_budget(tmp_path):
    """The teacher's steps are part of ``train.timesteps``: the algorithm trains the rest; the run logs what the
    warm start measured."""
    from mlflow import MlflowClient
    from runner_helpers import QUICK, uri_of

    from uavexp import api

    uri = uri_of(tmp_path)
    warm = ["train.warm_start=heuristic", "train.warm_start_steps=1024", "train.warm_start_epochs=2"]
    small = ["train.timesteps=2048", "algo.kwargs.n_steps=64", "render.episodes=0"]
    overrides = [*QUICK, *warm, *small, f"tracking.uri={uri}"]
    records = api.train(overrides, out_dir=tmp_path / "out")
    metrics = MlflowClient(uri).get_run(records.attrs["run_id"]).data.metrics
    assert metrics["warm_start/steps"] == 1024 and 0 <= metrics["warm_start/accuracy"] <= 1
    assert metrics["warm_start/episodes"] >= 0 and metrics["warm_start/wall_time_s"] > 0
    assert metrics["time/total_timesteps"] == 2048 - 1024
