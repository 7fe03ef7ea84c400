"""The store sets each experiment up for the MLflow UI: the model-training view, the completion columns, a text."""

from __future__ import annotations

import json

import pytest
from mlflow.tracking import MlflowClient
from runner_helpers import uri_of

from uavexp import tracking
from uavexp.tracking import store


def view_columns(client: MlflowClient, exp_id: str) -> list[str]:
    """The view's columns; the grid's column order is the same (the UI sorts metric columns by name otherwise)."""
    view = json.loads(client.get_experiment(exp_id).tags[store.VIEW_TAG])
    assert view["columnOrder"] == view["selectedColumns"]
    return view["selectedColumns"]


def test_a_new_experiment_opens_on_its_runs_table_with_completion_per_obstacle_count(tmp_path):
    client = tracking.connect(uri_of(tmp_path))
    exp_id = tracking.experiment_id(client, "study", "What this study holds.")
    tags = client.get_experiment(exp_id).tags
    assert tags[store.KIND_TAG] == "custom_model_development"  # not the UI's GenAI onboarding
    assert tags[store.NOTE_TAG].startswith("What this study holds.\n\n") and "completion_N" in tags[store.NOTE_TAG]
    assert view_columns(client, exp_id) == [f"metrics.`completion_{n}`" for n in (0, 5, 10)]
    assert tracking.dashboard_url("http://127.0.0.1:5000/", exp_id) == (
        f"http://127.0.0.1:5000/#/experiments/{exp_id}/runs?workflowType=machine_learning&viewStateShareKey=uavexp"
    )


def test_other_obstacle_counts_join_the_view_and_an_older_experiment_is_set_up(tmp_path):
    client = tracking.connect(uri_of(tmp_path))
    old = client.create_experiment("older")  # as made before this store set experiments up
    assert store.KIND_TAG not in client.get_experiment(old).tags
    assert tracking.experiment_id(client, "older") == old
    assert client.get_experiment(old).tags[store.KIND_TAG] == store.KIND
    store.show_completion(client, old, (30, 5))
    store.show_completion(client, old, (5,))  # already shown: unchanged
    assert view_columns(client, old) == [f"metrics.`completion_{n}`" for n in (0, 5, 10, 30)]


@pytest.mark.e2e
def test_a_job_logs_the_completion_columns(tmp_path):
    client = tracking.connect(uri_of(tmp_path))
    run = tracking.open_run(client, "study", "r", "eval")
    run.log_completion({0: 1.0, 20: 0.5})
    run.end()
    assert tracking.get_run(client, run.run_id).metrics == {"completion_0": 1.0, "completion_20": 0.5}
    assert "metrics.`completion_20`" in view_columns(client, tracking.get_run(client, run.run_id).experiment_id)
