"""A training run's policy is an MLflow model: pyfunc, with a signature, listed among the experiment's models."""

from __future__ import annotations

import mlflow
import numpy as np
import pytest
from runner_helpers import uri_of

from uavexp import api
from uavexp.agents.learned import load_model
from uavexp.envs.sb3 import UAVNavVecEnv

#: Every test here trains or starts processes: the fast tier leaves them out. One worker of ``--dist
#: loadgroup`` takes them all: the module's run is trained once.
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("pyfunc_trained")]

TINY = [
    "train=quick",
    "eval=quick",
    "train.n_envs=2",
    "train.timesteps=128",
    "algo.kwargs.n_steps=64",
    "algo.kwargs.batch_size=64",
    "algo.kwargs.n_epochs=1",
    "eval.episodes=2",
    "eval.trajectories=0",
    "render.episodes=0",
]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pyfunc")
    uri = uri_of(tmp)
    records = api.train([*TINY, f"tracking.uri={uri}"], out_dir=tmp / "out")
    return uri, records.attrs["run_id"], records.attrs["model"]


def test_the_policy_loads_as_a_pyfunc_and_acts_as_the_sb3_model(trained):
    uri, run_id, zip_path = trained
    mlflow.set_tracking_uri(uri)
    model = mlflow.pyfunc.load_model(f"runs:/{run_id}/policy")
    signature = model.metadata.signature
    assert signature.inputs.to_dict()[0]["tensor-spec"] == {"dtype": "float32", "shape": (-1, 40)}
    assert signature.outputs.to_dict()[0]["tensor-spec"] == {"dtype": "int64", "shape": (-1,)}
    env = UAVNavVecEnv(16, config=api.config(TINY).sim())
    env.seed(123)
    obs = env.reset()
    sb3 = load_model(zip_path, inference=True)
    np.testing.assert_array_equal(model.predict(obs), sb3.predict(obs, deterministic=True)[0])


def test_the_policy_is_among_the_experiment_s_models(trained):
    uri, run_id, _ = trained
    mlflow.set_tracking_uri(uri)
    exp = mlflow.get_experiment_by_name("uavexp")
    models = mlflow.search_logged_models(experiment_ids=[exp.experiment_id], output_format="list")
    assert [(m.name, m.source_run_id) for m in models] == [("policy", run_id)]
    assert "model/model.zip" in {a.path for a in mlflow.MlflowClient(uri).list_artifacts(run_id, "model")}


def test_no_model_is_logged_with_log_model_false(tmp_path):
    uri = uri_of(tmp_path)
    api.train([*TINY, f"tracking.uri={uri}", "tracking.log_model=false"], out_dir=tmp_path / "out")
    mlflow.set_tracking_uri(uri)
    exp = mlflow.get_experiment_by_name("uavexp")
    assert mlflow.search_logged_models(experiment_ids=[exp.experiment_id], output_format="list") == []


def test_logging_the_model_leaves_mlflows_current_experiment_alone(trained):
    import os

    from mlflow.tracking import fluent

    assert fluent._active_experiment_id is None and "MLFLOW_EXPERIMENT_ID" not in os.environ
