"""Sweeps beyond one machine: the Ray and submitit launchers logging to a real `mlflow server`, and `uavexp-tune`.

The slow tests start the real systems on 127.0.0.1 and stop them: a Ray
cluster (``ray start --head``, joined as an existing cluster, so its workers
share nothing with the sweep's process but the network), an ``mlflow server``
on a temporary SQLite file with proxied artifacts (so the jobs need no shared
disk for results), and submitit's local executor.
"""

from __future__ import annotations

import importlib.util
import os
import secrets
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import pandas as pd
import pytest
import yaml
from mlflow.tracking import MlflowClient
from runner_helpers import BIN, QUICK, TRAIN_ARTIFACTS, artifact_paths, env, free_port, run_cli, runs_of, uri_of

from uavexp import api
from uavexp.apps import tune
from uavexp.apps.space import load_space, spaces
from uavexp.cli import check_command_line, compose, expand_sweep
from uavexp.config import ExperimentConfig

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e

#: The tests of a Ray cluster run one after another, on one pytest worker: ``ray stop --force`` (the fixture's
#: end) stops every Ray process of the machine, another worker's cluster included.
ONE_RAY_CLUSTER = pytest.mark.xdist_group("ray_cluster")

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


def test_an_interval_sweep_is_checked_at_its_start():
    jobs = expand_sweep(
        ["seed=0,1", "algo.kwargs.learning_rate=interval(0.0001,0.001)", "algo.kwargs.n_epochs=int(interval(3,9))"]
    )
    assert jobs[1] == ["seed=1", "algo.kwargs.learning_rate=0.0001", "algo.kwargs.n_epochs=3"]


def test_a_misspelt_interval_key_is_refused_before_the_sweep(tmp_path):
    proc = run_cli("uavexp-train", ["-m", "algo.kwargs.bogus=interval(0,1)"], tmp_path, timeout=120)
    assert proc.returncode == 2 and "bogus" in proc.stderr, proc.stderr


def test_a_launcher_without_its_plugin_names_the_extra(monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if "ray_launcher" in name else real(name, *a)
    )
    with pytest.raises(SystemExit) as stop:
        check_command_line("uavexp-train", "config", ["-m", "hydra/launcher=ray", "seed=0,1"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "hydra-ray-launcher" in err and ".[distributed]" in err, err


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


def _tune_error(capsys, args: list[str]) -> str:
    """uavexp-tune's one-line error (exit 2, no traceback) for ``args``, in this process."""
    with pytest.raises(SystemExit) as stop:
        tune.main(args)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.startswith("uavexp-tune: error:") and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--space", "SPACE"], "bogus_rate"),
        (["--seeds", "3"], "--seeds 3"),  # a test seed
        (["--seeds", "100"], "--seeds 100"),  # its training worlds from 1,000,000: the test worlds
        (["--eval-seed", "1000500"], "--eval-seed 1000500"),
        (["~algo.kwargs.clip_range"], "~algo.kwargs.clip_range"),
        (["--sampler-seed", "-1"], "--sampler-seed"),
        (["--storage", "bogus://x"], "--storage"),
        (["--space", "NOT_YAML"], "--space"),
        (["--algo", "sac"], "--algo 'sac'"),
        (["+train.worlds={urban5:1,nope:1}"], "train.worlds.nope"),
    ],
)
def test_tune_refuses_bad_input_in_one_line_before_tracking_anything(tmp_path, capsys, args, needle):
    (tmp_path / "space.yaml").write_text("algo.kwargs.bogus_rate: {low: 0.1, high: 0.2}\n")
    (tmp_path / "bad.yaml").write_text("a: [1, 2\n")
    args = [
        str(tmp_path / "space.yaml") if a == "SPACE" else str(tmp_path / "bad.yaml") if a == "NOT_YAML" else a
        for a in args
    ]
    uri = uri_of(tmp_path, fresh=True)
    err = _tune_error(capsys, [*args, "--trials", "1", "--out", str(tmp_path / "out"), *TINY, f"tracking.uri={uri}"])
    assert needle in err
    assert not (tmp_path / "mlflow.db").exists() or runs_of(uri, "tune") == []


def _best_matches_trial(tmp_path: Path, base: list[str], values: dict) -> ExperimentConfig:
    """Write the best config of ``base`` and ``values``; it composes and trains what the trial trained."""
    overrides = [*base, *tune.trial_overrides(values)]
    tune.write_best(tmp_path, overrides, "# test")
    best = tune.compose_best(tmp_path)
    trial = api.config(overrides)
    for group in ("world", "energy", "reward", "selector", "algo", "train", "resources"):
        assert getattr(best, group) == getattr(trial, group), group
    return best


@pytest.mark.parametrize(
    ("base", "values"),
    [
        (["reward=shaped", "train.timesteps=1000"], {"algo.kwargs.learning_rate": 0.0005, "algo.kwargs.n_epochs": 4}),
        (["reward=shaped", "+experiment=recipe"], {"algo.kwargs.gamma": 0.98}),  # a group before an experiment
        (["algo.kwargs.policy_kwargs.net_arch=[32,32]", "world.observation=extended"], {"reward": "paper"}),
        (["train.obstacles=[0,5,10]", "++reward.terms.success=50"], {"algo.kwargs.ent_coef": 0.001}),
    ],
)
def test_the_best_config_composes_and_trains_what_the_trial_trained(tmp_path, base, values):
    best = _best_matches_trial(tmp_path, [*base, "seed=50", "eval.episodes=3", "tracking.uri=sqlite:///x.db"], values)
    # the trial's own seed, evaluation and store are not carried into the config to train
    assert best.seed == 0 and best.eval.seed == api.config().eval.seed and best.tracking.uri is None


def test_the_best_config_brings_an_experiment_of_the_users_config_dir(tmp_path):
    mine = tmp_path / "mine" / "experiment"
    mine.mkdir(parents=True)
    (mine / "small.yaml").write_text(
        "# @package _global_\ntrain:\n  n_envs: 4\nhydra:\n  sweeper:\n    params:\n      seed: 0,1\n"
    )
    search = f"hydra.searchpath=['file://{tmp_path / 'mine'}']"
    best = _best_matches_trial(tmp_path / "out", [search, "+experiment=small"], {"algo.kwargs.n_epochs": 3})
    assert best.train.n_envs == 4 and (tmp_path / "out" / "experiment" / "small.yaml").exists()
    full = compose("config", ["hydra.searchpath=['file://%s']" % (tmp_path / "out"), "+experiment=tuned"], True)
    assert full.hydra.sweeper.params is None  # the trials did not sweep the experiment's seeds


@pytest.mark.parametrize("algo", spaces())
def test_every_shipped_search_space_composes_with_its_algorithm_on_the_tuning_protocol(tmp_path, algo):
    """Every value a trial of ``uavexp-tune --algo NAME +experiment=tuning`` could sample composes (each key at its
    ends and choices), on tuning worlds and seeds only, and the best config trains what the trials train."""
    args = tune.parser().parse_intermixed_args(["--algo", algo, "--out", str(tmp_path / "out"), "+experiment=tuning"])
    tuner = tune.Tuner(args, [f"algo={tune.START.get(algo, algo)}", "+experiment=tuning"], load_space(None, algo))
    tuner.check()
    # trial 0: the preset's own values (SB3's defaults where it has none), inside the space
    start = tuner.incumbent()
    assert list(start) == [p.key for p in tuner.space]
    if algo == "a2c":
        assert start["algo.kwargs.n_steps"] == 5 and start["algo.kwargs.use_rms_prop"] is True  # SB3's defaults
    if algo == "ppo":
        assert start["algo.kwargs.n_steps"] == 64  # the recipe's conf/algo/ppo_tuned.yaml
    cfg = api.config(tuner.job_overrides({p.key: p.examples()[-1] for p in tuner.space}, 50, "x"))
    assert cfg.algo.name == algo and cfg.algo.kwargs["policy_kwargs"]["net_arch"] == [128, 128]
    assert (cfg.world.observation, cfg.selector.metric) == ("lookahead", "reach")  # map-free
    assert {"grid_city", "dynamic"} <= set(cfg.train.worlds) and cfg.eval.seed == tune.TUNE_EVAL_SEED


def test_a_study_continued_in_a_new_process_draws_new_values_not_its_first_ones_again(tmp_path):
    """A continued study's sampler is seeded by the trials it holds: a new process seeded as the first one drew the
    first process's startup samples again (RecurrentPPO's study, continued in another session, repeated its
    trials 1-3), and two processes continuing the same stored state draw the same values."""
    storage = f"sqlite:///{tmp_path / 'study.db'}"

    def tuner():  # what each new uavexp-tune process builds for this study
        out = str(tmp_path / "out")
        argv = ["--algo", "ppo", "--study", "s", "--storage", storage, "--out", out, "+experiment=tuning"]
        args = tune.parser().parse_intermixed_args(argv)
        return tune.Tuner(args, ["algo=ppo_tuned", "+experiment=tuning"], load_space(None, "ppo"))

    def draw(study, n):
        values = []
        for _ in range(n):
            trial = study.ask()
            values.append({p.key: p.suggest(trial) for p in tuner().space})
            study.tell(trial, 0.5)
        return values

    first = draw(tuner()._study(), 3)
    later = draw(tuner()._study(), 3)  # the same command again, as a new session runs it
    assert not any(v in first for v in later)
    again = tuner()._study()  # another process continuing from the same 6 stored trials draws the same
    assert again.sampler._rng.rng.random() == tuner()._study().sampler._rng.rng.random()


def test_a_space_extends_a_shipped_one_and_its_own_keys_win(tmp_path):
    space = tmp_path / "space.yaml"
    space.write_text(
        "extends: ppo\nalgo.kwargs.n_epochs: {low: 1, high: 2}\nalgo.kwargs.vf_coef: {low: 0.1, high: 1.0}\n"
    )
    params = {p.key: p for p in load_space(space)}
    assert params.keys() == {p.key for p in load_space(None, "ppo")} | {"algo.kwargs.vf_coef"}
    assert (params["algo.kwargs.n_epochs"].low, params["algo.kwargs.n_epochs"].high) == (1, 2)
    space.write_text("extends: nope\n")
    with pytest.raises(ValueError, match="'extends': 'nope'; valid: a2c, dqn"):
        load_space(space)


def test_tune_reads_overrides_between_options():
    args = tune.parser().parse_intermixed_args(["a=1", "--trials", "2", "b=2"])
    assert args.overrides == ["a=1", "b=2"] and args.trials == 2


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


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory):
    """A Ray cluster started by ``ray start --head`` on 127.0.0.1 (its address), stopped after the module's tests.

    One cluster serves both Ray tests (they run on one worker, ``ONE_RAY_CLUSTER``), as a team's cluster serves
    many sweeps: starting one takes half a minute on two busy cores. Ray 2.61 and later refuse to start a cluster
    without an authentication token: the cluster and every process that joins it (the sweeps' drivers here,
    through the environment) share one, as on a real cluster. Ray starts its workers at niceness 15, which on
    two cores shared with the suite's other workers (niceness 0) leaves the jobs almost no CPU (a 20 s sweep took
    300 s); the cluster runs them at 0 (``RAY_worker_niceness``, as a dedicated machine's cluster may).
    """
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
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
        cwd = tmp_path_factory.mktemp("ray")
        started = subprocess.run(
            cmd, env={**env(), "RAY_worker_niceness": "0"}, capture_output=True, text=True, timeout=180, cwd=cwd
        )
        try:
            assert started.returncode == 0, started.stdout[-2000:] + started.stderr[-2000:]
            yield f"127.0.0.1:{port}"
        finally:
            subprocess.run([str(BIN / "ray"), "stop", "--force"], env=env(), capture_output=True, timeout=120)
            shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
@ONE_RAY_CLUSTER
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
@ONE_RAY_CLUSTER
def test_a_ray_sweep_killed_through_its_driver_leaves_no_worker_training_and_resumes(
    tmp_path, ray_cluster, mlflow_server
):
    """SIGKILL to the driver alone (``kill -9`` on the command; the cluster's processes are not its children):
    Ray ends the dead driver's job, its workers with it, and ``resume=<parent>`` on the same cluster finishes the
    sweep. The short job finishes before the long one is killed."""
    from test_faults import JOB, killed_sweep_resumes

    url, _ = mlflow_server
    work = tmp_path / "work"
    work.mkdir()
    sweep = ["-m", *JOB, "train.timesteps=2048,8192", "train.checkpoint_freq=2048", "hydra/launcher=ray"]
    sweep += [f"hydra.launcher.ray.init.address={ray_cluster}", "tracking=server", f"tracking.uri={url}"]
    killed_sweep_resumes(work, url, sweep, 2, lambda pid: os.kill(pid, signal.SIGKILL))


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
def test_a_short_optuna_search_tracks_every_trial_and_writes_a_config_that_composes(tmp_path):
    uri = uri_of(tmp_path)
    out = tmp_path / "tune"
    args = ["--trials", "2", "--seeds", "50", "51", "--eval-episodes", "2", "--out", str(out), "--study", "t"]
    proc = run_cli("uavexp-tune", [*args, *TINY, "eval.obstacles=[0,5]", f"tracking.uri={uri}"], tmp_path, 600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    runs = runs_of(uri, "tune")
    kinds = {k: [r for r in runs if r.data.tags.get("uavexp.kind") == k] for k in ("tune", "trial", "train")}
    assert [len(kinds[k]) for k in ("tune", "trial", "train")] == [1, 2, 4], [r.info.run_name for r in runs]
    assert {r.info.status for r in runs} == {"FINISHED"}
    study = kinds["tune"][0]
    assert {t.data.tags["mlflow.parentRunId"] for t in kinds["trial"]} == {study.info.run_id}
    client = MlflowClient(uri)
    scores = {}
    for trial in kinds["trial"]:
        jobs = [r for r in kinds["train"] if r.data.tags.get("mlflow.parentRunId") == trial.info.run_id]
        assert sorted(j.data.params["seed"] for j in jobs) == ["50", "51"]  # several seeds per trial
        rates = []
        for job in jobs:
            assert job.data.params["eval.seed"] == "2000000"  # the tuning worlds, not the test worlds
            for key in ("algo.kwargs.learning_rate", "algo.kwargs.n_epochs"):
                assert float(job.data.params[key]) == float(trial.data.params[key])  # trained with the trial's values
            dst = tmp_path / "dl" / job.info.run_id
            dst.mkdir(parents=True)
            records = pd.read_csv(client.download_artifacts(job.info.run_id, "eval/episodes.csv", str(dst)))
            assert len(records) == 2 * 2
            rates.append((records["outcome"] == "success").mean())
        assert trial.data.metrics["tune/objective"] == pytest.approx(sum(rates) / 2)  # the mean over the seeds
        scores[trial.info.run_id] = trial.data.metrics["tune/objective"]
    assert study.data.metrics["tune/best_objective"] == max(scores.values())
    assert scores[study.data.tags["uavexp.best_trial_run"]] == max(scores.values())
    assert {"trials.csv", "tuned.yaml"} <= artifact_paths(client, study.info.run_id)
    # the best config composes for uavexp-train, with the best trial's values
    best = client.get_run(study.data.tags["uavexp.best_trial_run"]).data.params
    text = (out / "experiment" / "tuned.yaml").read_text()
    assert text.startswith("# @package _global_")
    cfg = tune.compose_best(out)
    assert cfg.algo.kwargs["n_epochs"] == int(best["algo.kwargs.n_epochs"])
    assert cfg.algo.kwargs["learning_rate"] == pytest.approx(float(best["algo.kwargs.learning_rate"]))
    assert yaml.safe_load(text)["train"]["timesteps"] == 256
