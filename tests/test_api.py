"""The Python API (uavexp.api): compose, evaluate and train in this process, against temporary SQLite stores."""

from __future__ import annotations

from pathlib import Path

import mlflow
import pandas as pd
import pytest
from hydra.core.hydra_config import HydraConfig
from mlflow.tracking import MlflowClient
from runner_helpers import artifact_paths, runs_of, uri_of

from uavexp import api
from uavexp.agents import ClimbCruisePolicy
from uavexp.agents.learned import load_model
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.experiment.evaluate import evaluate
from uavexp.report.tables import summarize
from uavexp.sim import presets

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e

COLUMNS = [
    "episode_seed",
    "obstacles",
    "outcome",
    "steps",
    "path_length_m",
    "energy_used_j",
    "charges",
    "initial_battery",
    "d_start_target_m",
    "d_start_cs_m",
    "d_cs_target_m",
]
#: A tiny evaluation: 4 episodes on 0 and 5 obstacles, no figures.
TINY_EVAL = {"eval.obstacles": [0, 5], "eval.episodes": 4, "eval.trajectories": 0}
#: A tiny training: four PPO rollouts of 2 envs x 64 steps on one thread, no checkpoints in between.
TINY_TRAIN = {
    "train.timesteps": 512,
    "train.n_envs": 2,
    "train.checkpoint_freq": 0,
    "train.eval_freq": 0,
    "train.torch_threads": 1,
    "train.progress_bar": False,
}


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> str:
    """One temporary SQLite store for the tests that run jobs (creating one takes seconds)."""
    return uri_of(tmp_path_factory.mktemp("store"))


def test_compose_applies_list_and_keyword_overrides(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the package's configs, not ./conf
    cfg = api.compose(["world=urban10", "reward=paper"], seed=2, **{"eval.episodes": 7, "eval.obstacles": [0, 5]})
    assert "hydra" not in cfg
    assert cfg.world.n_obstacles == 10 and cfg.seed == 2
    assert cfg.eval.episodes == 7 and list(cfg.eval.obstacles) == [0, 5]
    assert dict(cfg.reward.terms) == presets.load("reward", "paper")["terms"]
    assert cfg.world.observation == "lookahead"  # conf/config.yaml's recipe under the group's value
    typed = api.config()
    assert typed.world.n_obstacles == 5 and typed.algo.kwargs["n_steps"] == 64 and typed.eval.episodes == 1000
    assert dict(typed.reward.terms) == presets.load("reward", "shaped_charge")["terms"]


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["train.timestepz=5"], "train.timestepz"),
        (["train.timesteps=0"], "train.timesteps"),
        (["train.timesteps=many"], "train.timesteps"),
        (["world=nope"], "world/nope"),
        (["policy=bogus"], "policy"),
        (["seed=0,1"], "seed"),
    ],
)
def test_a_bad_override_raises_value_error_naming_the_key(overrides, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        api.compose(overrides)


def test_a_bad_override_runs_nothing(tmp_path):
    uri = uri_of(tmp_path, fresh=True)
    with pytest.raises(ValueError, match=r"eval\.episodes"):
        api.evaluate(policy="heuristic", **{"eval.episodes": 0, "tracking.uri": uri}, out_dir=tmp_path / "out")
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="overrides="):
        api.train("seed=1")  # a string, not a list


def test_keyword_values_become_hydra_overrides():
    assert api.overrides_of(None, seed=1, policy=None, x=True, y=[0, 5], z="a b", w="sqlite:///t/m.db") == [
        "seed=1",
        "policy=null",
        "x=true",
        "y=[0,5]",
        "z='a b'",
        "w=sqlite:///t/m.db",
    ]
    with pytest.raises(ValueError, match="override value"):
        api.overrides_of(tracking={"uri": None})


def test_evaluate_a_baseline_returns_its_episode_records(store, tmp_path):
    uri = store
    df = api.evaluate(["policy=heuristic"], **TINY_EVAL, **{"tracking.uri": uri}, out_dir=tmp_path / "out")
    assert list(df.columns) == COLUMNS
    assert len(df) == 8 and sorted(set(df["obstacles"])) == [0, 5]
    assert df.groupby("obstacles")["episode_seed"].apply(list).tolist() == [list(range(1_000_000, 1_000_004))] * 2
    assert set(df["outcome"]) <= {"success", "collision", "low_battery", "stuck"}
    # The same episodes as the evaluation library gives for the climb-and-cruise heuristic.
    cfg = api.config(policy="heuristic", **TINY_EVAL)
    sim = cfg.sim()
    direct = evaluate(ClimbCruisePolicy(sim), sim, [0, 5], 4, cfg.eval.seed)
    pd.testing.assert_frame_equal(df, direct, check_dtype=False)
    # One FINISHED eval run in the given store, holding those records; Hydra's job context is gone again.
    assert df.attrs["tracking_uri"] == uri and df.attrs["out_dir"] == str(tmp_path / "out")
    (run,) = [r for r in runs_of(uri) if r.info.run_id == df.attrs["run_id"]]
    assert run.info.status == "FINISHED"
    assert run.info.run_name == "eval-heuristic-s0" and run.data.tags["uavexp.kind"] == "eval"
    assert run.data.params["eval.episodes"] == "4" and run.data.params["policy"] == "heuristic"
    completion = summarize(df).set_index("obstacles")["completion_rate"]
    assert run.data.metrics["eval/obstacles_5/completion_rate"] == pytest.approx(completion[5])
    logged = MlflowClient(uri).download_artifacts(run.info.run_id, "eval/episodes.csv", str(tmp_path))
    pd.testing.assert_frame_equal(df, pd.read_csv(logged, float_precision="round_trip"))
    assert not HydraConfig.initialized() and mlflow.active_run() is None


def test_a_users_active_run_is_left_alone(store, tmp_path):
    before = len(runs_of(store))
    mlflow.set_tracking_uri(store)
    with mlflow.start_run() as mine:
        with pytest.raises(RuntimeError, match="is active"):
            api.evaluate(policy="random", **TINY_EVAL, **{"tracking.uri": store}, out_dir=tmp_path / "o")
        assert mlflow.active_run().info.run_id == mine.info.run_id
    assert MlflowClient(store).get_run(mine.info.run_id).info.status == "FINISHED"
    assert len(runs_of(store)) == before and not (tmp_path / "o").exists()


def test_train_runs_the_cli_job_and_returns_the_final_evaluation(store, tmp_path):
    uri = store
    overrides = {**TINY_TRAIN, "eval.obstacles": [0], "eval.episodes": 3, "eval.trajectories": 0, "tracking.uri": uri}
    df = api.train(["train=quick"], **overrides, out_dir=tmp_path / "train")
    assert list(df.columns) == COLUMNS and len(df) == 3 and set(df["obstacles"]) == {0}
    client = MlflowClient(uri)
    run = client.get_run(df.attrs["run_id"])
    assert run.info.status == "FINISHED" and run.info.run_name == "ppo-shaped_charge-urban5-s0"
    assert run.data.tags["uavexp.kind"] == "train" and run.data.tags["uavexp.output_dir"] == str(tmp_path / "train")
    assert run.data.params["train.timesteps"] == "512" and run.data.params["train.n_envs"] == "2"
    assert "train.timesteps=512" in run.data.tags["uavexp.overrides"]
    assert run.data.metrics["eval/obstacles_0/completion_rate"] == pytest.approx((df["outcome"] == "success").mean())
    assert {"config.yaml", "model/model.zip", "eval/episodes.csv"} <= artifact_paths(client, run.info.run_id)
    model_path = Path(df.attrs["model"])
    assert model_path == tmp_path / "train" / "model.zip"
    space = UAVNavVecEnv(1, config=api.config().sim()).observation_space
    model = load_model(model_path, algo="ppo", observation_space=space)
    assert model.num_timesteps == 512
    # Evaluating the run again (its stored config, the same episode seeds) gives the same records.
    again = api.evaluate(
        run=df.attrs["run_id"],
        **{"eval.obstacles": [0], "eval.episodes": 3, "eval.trajectories": 0, "tracking.uri": uri},
        out_dir=tmp_path / "again",
    )
    pd.testing.assert_frame_equal(df, again)
    assert again.attrs["run_id"] != df.attrs["run_id"]
    assert client.get_run(again.attrs["run_id"]).data.tags["uavexp.evaluated_run"] == df.attrs["run_id"]


UNGUARDED = """
from uavexp import api
api.evaluate(["policy=heuristic", "eval.obstacles=[0,5]", "eval.episodes=1000", "eval.trajectories=0",
              "render.episodes=0", "train.torch_threads=2", "tracking.uri={uri}"])  # two worker processes
print("finished")
"""


def test_a_script_without_a_main_guard_stops_with_the_fix_and_runs_no_job_in_a_worker(tmp_path):
    """The evaluation's workers import the user's script again (forkserver or spawn): the job the script starts
    there is refused at once, naming the guard, instead of running a second job inside a worker."""
    import subprocess
    import sys

    uri = uri_of(tmp_path)
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED.format(uri=uri))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode != 0 and "finished" not in proc.stdout
    assert 'put the script\'s calls under `if __name__ == "__main__":`' in proc.stderr, proc.stderr[-3000:]
    assert "ended without its results" in proc.stderr  # the script's own process says why it stopped
    assert [r.info.status for r in runs_of(uri)] == []  # the policy never loaded: no run was started
