"""Sweeps beyond one machine: the Ray and submitit launchers logging to a real `mlflow server`, and `uavexp-tune`.

The slow tests start the real systems on 127.0.0.1 and stop them: a Ray
cluster (``ray start --head``, joined as an existing cluster, so its workers
share nothing with the sweep's process but the network), an ``mlflow server``
on a temporary SQLite file with proxied artifacts (so the jobs need no shared
disk for results), and submitit's local executor.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import pandas as pd
import pytest
import yaml
from mlflow.tracking import MlflowClient
from runner_helpers import BIN, QUICK, TRAIN_ARTIFACTS, artifact_paths, env, free_port, run_cli, runs_of, uri_of

from uavexp import api
from uavexp.cli import compose, expand_sweep
from uavexp.tune import best_experiment, load_space

TINY = [*QUICK, "train.n_envs=2", "train.timesteps=256", "eval.episodes=2", "eval.trajectories=0", "render.episodes=0"]


# ---------------------------------------------------------------------------------------------- fast
@pytest.mark.parametrize(
    ("overrides", "want"),
    [
        (["hydra/launcher=ray"], {"ray.remote.num_cpus": 1, "ray.remote.max_calls": 1, "ray.init.address": None}),
        (["hydra/launcher=ray", "resources.cpus_per_job=3"], {"ray.remote.num_cpus": 3}),
        (["hydra/launcher=submitit_local"], {"cpus_per_task": 1, "mem_gb": 4, "timeout_min": 120}),
        (["hydra/launcher=submitit_slurm", "resources=large"], {"cpus_per_task": 4, "mem_gb": 8, "timeout_min": 480}),
    ],
)
def test_launcher_presets_take_their_resources_from_the_config(overrides, want):
    launcher = compose("config", overrides, return_hydra_config=True).hydra.launcher
    for key, value in want.items():
        node = launcher
        for part in key.split("."):
            node = node[part]
        assert node == value, key
    assert "hydra_plugins" in launcher["_target_"]


def test_bad_resources_name_the_key():
    proc = run_cli("uavexp-train", ["resources.cpus_per_job=0"], Path(tempfile.gettempdir()), timeout=120)
    assert proc.returncode == 2 and "resources.cpus_per_job" in proc.stderr, proc.stderr


def test_an_interval_sweep_is_left_to_the_sweeper():
    assert expand_sweep(["seed=0,1", "algo.kwargs.learning_rate=interval(0.0001,0.001)"]) == [["seed=0"], ["seed=1"]]


def test_search_space_errors_name_the_entry(tmp_path):
    bad = tmp_path / "space.yaml"
    for text, needle in [
        ("algo.kwargs.gamma: {low: 0.99, high: 0.9}", "algo.kwargs.gamma"),
        ("algo.kwargs.learning_rate: {low: 0, high: 0.1, log: true}", "algo.kwargs.learning_rate"),
        ("algo.kwargs.n_epochs: {choices: []}", "algo.kwargs.n_epochs"),
        ("algo.kwargs.n_epochs: 3", "algo.kwargs.n_epochs"),
    ]:
        bad.write_text(text)
        with pytest.raises(ValueError, match=needle.replace(".", r"\.")):
            load_space(bad)


def test_tune_rejects_a_key_the_config_lacks_before_tracking_anything(tmp_path):
    space = tmp_path / "space.yaml"
    space.write_text("algo.kwargs.bogus_rate: {low: 0.1, high: 0.2}\n")
    uri = uri_of(tmp_path)
    proc = run_cli("uavexp-tune", ["--space", str(space), "--trials", "1", f"tracking.uri={uri}"], tmp_path, 120)
    assert proc.returncode == 2, proc.stderr
    assert "bogus_rate" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "mlflow.db").exists() or runs_of(uri, "tune") == []


def test_the_best_config_composes_for_uavexp_train(tmp_path):
    text = best_experiment(
        ["reward=shaped", "train.timesteps=1000", "seed=50", "eval.episodes=3", "tracking.uri=sqlite:///x.db"],
        {"algo.kwargs.learning_rate": 0.0005, "algo.kwargs.n_epochs": 4},
        "# test",
    )
    (tmp_path / "experiment").mkdir()
    (tmp_path / "experiment" / "tuned.yaml").write_text(text)
    cfg = api.config([f"hydra.searchpath=['file://{tmp_path}']", "+experiment=tuned"])
    assert cfg.algo.kwargs["learning_rate"] == 0.0005 and cfg.algo.kwargs["n_epochs"] == 4
    assert cfg.train.timesteps == 1000 and cfg.reward.terms == api.config(["reward=shaped"]).reward.terms
    # the trial's own seed, evaluation and store are not carried into the config to train
    assert cfg.seed == 0 and cfg.eval.episodes == api.config().eval.episodes and cfg.tracking.uri is None


# ---------------------------------------------------------------------------------------------- slow
def _check_children(url: str, tmp: Path, n: int, threads: str) -> list:
    """One sweep parent and ``n`` FINISHED training runs under it in the server, with metrics and artifacts."""
    client = MlflowClient(url)
    runs = runs_of(url)
    parents = [r for r in runs if r.data.tags.get("uavexp.kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("uavexp.kind") == "train"]
    assert len(parents) == 1 and len(children) == n, [(r.info.run_name, r.info.status) for r in runs]
    assert {r.info.status for r in runs} == {"FINISHED"}, [(r.info.run_name, r.info.status) for r in runs]
    assert {c.data.tags.get("mlflow.parentRunId") for c in children} == {parents[0].info.run_id}
    assert sorted(int(c.data.params["seed"]) for c in children) == list(range(n))
    for c in children:
        assert c.data.metrics["time/total_timesteps"] >= 256
        assert {"eval/obstacles_0/completion_rate", "eval/obstacles_10/stuck_rate"} <= set(c.data.metrics)
        assert c.data.params["train.torch_threads_used"] == threads
        assert c.info.artifact_uri.startswith("mlflow-artifacts:")  # uploaded through the server
        assert artifact_paths(client, c.info.run_id) >= TRAIN_ARTIFACTS
        dst = tmp / "dl" / c.info.run_id
        dst.mkdir(parents=True)
        records = pd.read_csv(client.download_artifacts(c.info.run_id, "eval/episodes.csv", str(dst)))
        assert len(records) == 2 * 3
    return children


@pytest.fixture
def ray_cluster(tmp_path):
    """A Ray cluster started by ``ray start --head`` on 127.0.0.1 (its address), stopped afterwards."""
    port = free_port()
    temp = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # short: Ray's socket paths have a length limit
    cmd = [
        str(BIN / "ray"),
        "start",
        "--head",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        "--num-cpus=2",
        "--object-store-memory=100000000",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp}",
    ]
    started = subprocess.run(cmd, env=env(), capture_output=True, text=True, timeout=180, cwd=tmp_path)
    try:
        assert started.returncode == 0, started.stdout[-2000:] + started.stderr[-2000:]
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env(), capture_output=True, timeout=120)
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_a_ray_sweep_on_a_running_cluster_lands_in_one_tracking_server(tmp_path, ray_cluster, mlflow_server):
    url, _ = mlflow_server
    work = tmp_path / "work"
    work.mkdir()
    args = ["-m", *TINY, "seed=0,1", "hydra/launcher=ray", f"hydra.launcher.ray.init.address={ray_cluster}"]
    proc = run_cli("uavexp-train", [*args, "tracking=server", f"tracking.uri={url}"], work, timeout=400)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    children = _check_children(url, work, 2, threads="1")  # resources.cpus_per_job=1: one torch thread each
    assert len({c.data.tags["uavexp.pid"] for c in children}) == 2  # two Ray worker processes (max_calls=1)


@pytest.mark.slow
def test_a_submitit_local_sweep_lands_in_one_tracking_server(tmp_path, mlflow_server):
    url, _ = mlflow_server
    work = tmp_path / "work"
    work.mkdir()
    args = ["-m", *TINY, "seed=0,1", "hydra/launcher=submitit_local", "tracking=server", f"tracking.uri={url}"]
    proc = run_cli("uavexp-train", args, work, timeout=400)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    _check_children(url, work, 2, threads="1")
    assert list(work.glob("outputs/multirun/*/*/.submitit/*")), "submitit's job folders"


@pytest.mark.slow
def test_a_short_optuna_search_tracks_every_trial_and_writes_a_config_that_trains(tmp_path):
    uri = uri_of(tmp_path)
    out = tmp_path / "tune"
    args = ["--trials", "2", "--seeds", "50", "--eval-episodes", "2", "--out", str(out), "--study", "t"]
    proc = run_cli("uavexp-tune", [*args, *TINY, "eval.obstacles=[0,5]", f"tracking.uri={uri}"], tmp_path, 400)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    runs = runs_of(uri, "tune")
    kinds = {k: [r for r in runs if r.data.tags.get("uavexp.kind") == k] for k in ("tune", "trial", "train")}
    assert [len(kinds[k]) for k in ("tune", "trial", "train")] == [1, 2, 2], [r.info.run_name for r in runs]
    assert {r.info.status for r in runs} == {"FINISHED"}
    study = kinds["tune"][0]
    assert {t.data.tags["mlflow.parentRunId"] for t in kinds["trial"]} == {study.info.run_id}
    client = MlflowClient(uri)
    scores = {}
    for trial in kinds["trial"]:
        (job,) = [r for r in kinds["train"] if r.data.tags.get("mlflow.parentRunId") == trial.info.run_id]
        assert job.data.params["seed"] == "50" and job.data.params["eval.seed"] == "2000000"  # not the test worlds
        for key in ("algo.kwargs.learning_rate", "algo.kwargs.n_epochs"):
            assert float(job.data.params[key]) == float(trial.data.params[key])  # trained with the trial's values
        dst = tmp_path / "dl" / job.info.run_id
        dst.mkdir(parents=True)
        records = pd.read_csv(client.download_artifacts(job.info.run_id, "eval/episodes.csv", str(dst)))
        assert trial.data.metrics["tune/objective"] == pytest.approx((records["outcome"] == "success").mean())
        scores[trial.info.run_id] = trial.data.metrics["tune/objective"]
    assert study.data.metrics["tune/best_objective"] == max(scores.values())
    assert scores[study.data.tags["uavexp.best_trial_run"]] == max(scores.values())
    assert {"trials.csv", "tuned.yaml"} <= artifact_paths(client, study.info.run_id)
    # the best config composes for uavexp-train, with the best trial's values
    best = client.get_run(study.data.tags["uavexp.best_trial_run"]).data.params
    text = (out / "experiment" / "tuned.yaml").read_text()
    assert text.startswith("# @package _global_")
    cfg = api.config([f"hydra.searchpath=['file://{out}']", "+experiment=tuned"])
    assert cfg.algo.kwargs["n_epochs"] == int(best["algo.kwargs.n_epochs"])
    assert cfg.algo.kwargs["learning_rate"] == pytest.approx(float(best["algo.kwargs.learning_rate"]))
    assert yaml.safe_load(text)["train"]["timesteps"] == 256
