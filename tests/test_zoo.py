"""RL Zoo as a client: the shipped hyperparameter file is the recipe, and rl_zoo3.train trains the env with it."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import pytest
import yaml
from runner_helpers import env, uri_of

from uavexp import ENV_ID, api
from uavexp.sim.config import make_config
from uavexp.zoo import hyperparams_path

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e

#: RL Zoo's own keys; the rest go to the algorithm's constructor.
ZOO_KEYS = {"n_timesteps", "n_envs", "policy", "normalize", "env_kwargs"}


def hyperparams() -> dict:
    return yaml.safe_load(hyperparams_path("ppo").read_text())[ENV_ID]


def test_the_hyperparameter_file_is_the_training_recipe():
    hp = hyperparams()
    cfg = api.config()  # uavexp-train's defaults
    assert make_config(**hp["env_kwargs"]) == cfg.sim()
    assert {k: v for k, v in hp.items() if k not in ZOO_KEYS} == cfg.algo.kwargs and cfg.algo.name == "ppo"
    assert hp["policy"] == cfg.algo.policy and hp["normalize"] is False
    assert hp["n_envs"] == cfg.train.n_envs and hp["n_timesteps"] == cfg.train.timesteps
    with pytest.raises(ValueError, match="algo='sac'"):
        hyperparams_path("sac")


def test_the_docs_table_gives_the_file_s_values():
    """docs/rl_zoo.md's table of the recipe's hyperparameters says what the file says."""
    from pathlib import Path

    hp = hyperparams()
    rows = {}
    for line in (Path(__file__).resolve().parent.parent / "docs" / "rl_zoo.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        mappings = ("`env_kwargs`", "`policy_kwargs`")
        if len(cells) == 3 and cells[0].startswith("`") and "," in cells[1] and cells[0] not in mappings:
            keys = [k.strip(" `") for k in cells[0].split(",")]
            rows.update(zip(keys, (v.strip() for v in cells[1].split(","))))
    assert {"n_timesteps", "n_envs", "n_steps", "batch_size", "clip_range"} <= set(rows)
    for key, value in rows.items():
        assert float(value) == float(hp[key]), key


@pytest.mark.slow
def test_rl_zoo_trains_the_env_unmodified(tmp_path):
    pytest.importorskip("rl_zoo3", reason="RL Zoo is the 'zoo' extra: pip install -e '.[zoo]'")
    logs = tmp_path / "logs"
    cmd = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        ENV_ID,
        "--gym-packages",
        "uavexp",
        "-conf",
        str(hyperparams_path()),
        "-n",
        "2000",  # one rollout of the file's 64 envs x 64 steps
        "-f",
        str(logs),
        "--eval-freq",
        "-1",
        "--num-threads",
        "1",
        "--seed",
        "0",
    ]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    (model,) = logs.glob("ppo/uavexp-UAVNav-v0_*/uavexp-UAVNav-v0.zip")
    assert not list(tmp_path.rglob("events.out.tfevents*"))  # no tensorboard
    # Trained on the file's env (the extended observation), so our evaluation takes the model as it is.
    from stable_baselines3 import PPO

    trained = PPO.load(model, device="cpu")
    assert trained.num_timesteps >= 2000
    assert trained.observation_space == gym.make(ENV_ID, **hyperparams()["env_kwargs"]).observation_space
    assert trained.observation_space.shape != gym.make(ENV_ID).observation_space.shape
    df = api.evaluate(
        model=str(model),
        **{"eval.obstacles": [0], "eval.episodes": 2, "eval.trajectories": 0, "tracking.uri": uri_of(tmp_path)},
        out_dir=tmp_path / "eval",
    )
    assert len(df) == 2 and set(df["outcome"]) <= {"success", "collision", "low_battery", "stuck"}
