"""The console scripts end to end, against real SQLite MLflow stores in temporary directories."""

from __future__ import annotations

import math
import signal
import subprocess
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient
from runner_helpers import BIN, QUICK, TRAIN_ARTIFACTS, artifact_paths, env, run_cli, runs_of, uri_of

from uavexp.agents.learned import load_model
from uavexp.runtime import available_cores

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e


#: The tests of the ``trained`` run go to one xdist worker (``--dist loadgroup``), which trains it once.
TRAINED_ONCE = pytest.mark.xdist_group("cli_trained")


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, str]:
    """One tiny training run: (working dir, store URI, run id)."""
    tmp = tmp_path_factory.mktemp("train")
    uri = uri_of(tmp)
    proc = run_cli("uavexp-train", [*QUICK, f"tracking.uri={uri}"], tmp)
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = runs_of(uri)
    assert len(runs) == 1
    return tmp, uri, runs[0].info.run_id


@TRAINED_ONCE
def test_train_end_to_end_logs_metrics_params_and_artifacts(trained):
    tmp, uri, run_id = trained
    client = MlflowClient(uri)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.info.run_name == "ppo-shaped_charge-urban5-s0"
    m = run.data.metrics
    for n in (0, 5, 10):
        rates = [m[f"eval/obstacles_{n}/{r}_rate"] for r in ("completion", "collision", "low_battery", "stuck")]
        assert all(0.0 <= r <= 1.0 for r in rates)
        assert math.isclose(sum(rates), 1.0, abs_tol=1e-9)
        for r in ("completion", "collision", "low_battery", "stuck"):
            lo, hi = m[f"eval/obstacles_{n}/{r}_rate_lo"], m[f"eval/obstacles_{n}/{r}_rate_hi"]
            assert 0.0 <= lo <= m[f"eval/obstacles_{n}/{r}_rate"] <= hi <= 1.0
    # SB3's training metrics arrive through the MLflow output format, with their history.
    history = client.get_metric_history(run_id, "train/value_loss")
    assert len(history) >= 1 and all(math.isfinite(h.value) for h in history)
    assert client.get_metric_history(run_id, "time/fps")
    p = run.data.params
    assert p["world.n_obstacles"] == "5" and p["train.timesteps"] == "4096" and p["eval.episodes"] == "12"
    assert p["algo.name"] == "ppo" and p["reward.terms.success"] == "100.0"
    tags = run.data.tags
    assert "mlflow.source.git.commit" in tags and "version.stable-baselines3" in tags
    assert "| obstacles | episodes | completion %" in tags["mlflow.note.content"]  # the run page's description
    arts = artifact_paths(client, run_id)
    want = TRAIN_ARTIFACTS | {"figures/trajectories.png", "figures/training_curves.png"}
    assert arts >= want, f"{sorted(want - arts)} missing from {sorted(arts)}"
    local = Path(client.download_artifacts(run_id, "eval/episodes.csv", str(tmp)))
    import pandas as pd

    records = pd.read_csv(local)
    assert len(records) == 36 and set(records["obstacles"]) == {0, 5, 10}
    assert set(records["outcome"]) <= {"success", "collision", "low_battery", "stuck"}
    assert (
        records.groupby("obstacles")["episode_seed"]
        .apply(lambda s: sorted(s) == list(range(1_000_000, 1_000_012)))
        .all()
    )


def test_train_prints_the_breakdown_table(tmp_path):
    uri = uri_of(tmp_path)
    proc = run_cli(
        "uavexp-train", [*QUICK, "train.timesteps=1024", "eval.trajectories=0", f"tracking.uri={uri}"], tmp_path
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| obstacles | episodes | completion %" in proc.stdout
    assert "93.8 / 0.0 / 2.6 / 3.6" in proc.stdout  # the paper's row beside ours


@TRAINED_ONCE
def test_eval_of_a_run_a_model_and_a_baseline(trained, tmp_path):
    tmp, uri, run_id = trained
    # policy=random takes the baselines' path too (test_faults' probes run it)
    for arg in (f"run={run_id}", f"model={next(Path(tmp).rglob('model.zip'))}", "policy=heuristic"):
        args = [arg, "eval.episodes=10", "eval.trajectories=1", "render.episodes=0", f"tracking.uri={uri}"]
        proc = run_cli("uavexp-eval", args, tmp_path)
        assert proc.returncode == 0, (arg, proc.stderr[-2000:])
        assert "| 10 | 10 |" in proc.stdout
    kinds = [r.data.tags.get("uavexp.kind") for r in runs_of(uri)]
    assert kinds.count("eval") == 3


@TRAINED_ONCE
def test_eval_of_a_run_in_a_world_named_on_the_command_line_tests_it_there(trained, tmp_path):
    """``run=ID world=NAME``: the run's model and env, except the world the command names (zero-shot)."""
    _, uri, run_id = trained
    args = [f"run={run_id}", "world=windy", "world.n_obstacles=3", "eval.obstacles=[3]", "eval.episodes=4"]
    proc = run_cli("uavexp-eval", [*args, "render.episodes=0", "eval.trajectories=0", f"tracking.uri={uri}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = next(
        r
        for r in runs_of(uri)
        if r.data.tags.get("uavexp.evaluated_run") == run_id
        and "world=windy" in r.data.tags.get("uavexp.overrides", "")
    )
    params = run.data.params
    assert params["world.wind_speed_max_mps"] == "8.0" and params["world.n_obstacles"] == "3"
    trained_params = MlflowClient(uri).get_run(run_id).data.params
    assert params["world.observation"] == trained_params["world.observation"]  # the composed world: the recipe's
    for key in ("reward.terms.success", "selector.metric", "algo.name"):
        assert params[key] == trained_params[key], key


@TRAINED_ONCE
def test_eval_of_a_run_matches_its_training_evaluation(trained, tmp_path):
    """Same model, same episode seeds: byte-identical episode records."""
    _, uri, run_id = trained
    proc = run_cli(
        "uavexp-eval",
        [f"run={run_id}", "eval=quick", "eval.episodes=12", "eval.trajectories=0", f"tracking.uri={uri}"],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    client = MlflowClient(uri)
    eval_run = next(
        r
        for r in runs_of(uri)
        if r.data.tags.get("uavexp.evaluated_run") == run_id and r.data.params.get("eval.trajectories") == "0"
    )
    a = Path(client.download_artifacts(run_id, "eval/episodes.csv", str(tmp_path / "a"))).read_bytes()
    b = Path(client.download_artifacts(eval_run.info.run_id, "eval/episodes.csv", str(tmp_path / "b"))).read_bytes()
    assert a == b


@TRAINED_ONCE
def test_report_writes_table_csv_and_figure(trained, tmp_path):
    tmp, uri, _ = trained
    proc = run_cli("uavexp-report", ["experiment=uavexp", f"tracking.uri={uri}", f"out={tmp_path}"], tmp)
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / "report.md").read_text()
    group = "eval.episodes=12 eval.trajectories=2 eval=quick train.n_envs=4 train=quick"  # overrides less bookkeeping
    assert f"| {group} | 5 | 1 |" in md and "91.8" in md
    assert (tmp_path / "report.csv").stat().st_size > 0 and (tmp_path / "completion.png").stat().st_size > 0
    bad = run_cli("uavexp-report", ["experiment=nope", f"tracking.uri={uri}"], tmp)
    assert bad.returncode == 2 and "experiment='nope'" in bad.stderr and "Traceback" not in bad.stderr


def test_report_groups_runs_by_their_overrides_less_the_seed():
    from uavexp.report.study import group_of

    assert group_of("reward=paper seed=2 tracking.uri=sqlite:///x.db") == "reward=paper"
    assert group_of("seed=1 hydra.launcher.n_jobs=2") == "defaults"
    assert group_of("+experiment=paper_table2 seed=0") == "+experiment=paper_table2"


def test_multirun_with_joblib_gives_one_parent_and_two_children(tmp_path):
    uri = uri_of(tmp_path)
    proc = run_cli(
        "uavexp-train",
        [
            "-m",
            *QUICK,
            "train.timesteps=1024",
            "eval.episodes=5",
            "eval.trajectories=0",
            "render.episodes=0",
            "seed=0,1",
            "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2",
            f"tracking.uri={uri}",
        ],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = runs_of(uri)
    parents = [r for r in runs if r.data.tags.get("uavexp.kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("uavexp.kind") == "train"]
    assert len(parents) == 1 and len(children) == 2
    assert {c.data.tags["mlflow.parentRunId"] for c in children} == {parents[0].info.run_id}
    assert all(r.info.status == "FINISHED" for r in runs)
    assert sorted(c.info.run_name for c in children) == ["ppo-shaped_charge-urban5-s0", "ppo-shaped_charge-urban5-s1"]
    assert all("eval/obstacles_10/completion_rate" in c.data.metrics for c in children)
    # two parallel jobs share the cores this process may run on (on 2 cores: one torch thread each)
    assert {c.data.params["train.torch_threads_used"] for c in children} == {str(max(1, available_cores() // 2))}
    # The parent carries the comparison of its jobs: uavexp-report's table as its description, files as artifacts.
    note = parents[0].data.tags["mlflow.note.content"]
    assert "| swept | obstacles | seeds | completion %" in note and "finished jobs of this sweep (2 runs)" in note
    table = [line for line in note.splitlines() if line.startswith("| defaults |") and line.count("|") > 8]
    assert [line.split(" | ")[1:3] for line in table] == [
        ["0", "2"],
        ["5", "2"],
        ["10", "2"],
    ]  # the shared overrides said once: one group of two seeds per obstacle count
    client = MlflowClient(uri)
    assert {a.path for a in client.list_artifacts(parents[0].info.run_id, "report")} >= {
        "report/report.md",
        "report/report.csv",
        "report/runs.csv",
        "report/completion.png",
    }


@pytest.mark.parametrize(
    ("args", "key"),
    [
        (["trian.timesteps=5"], "trian"),  # unknown key
        (["train.timesteps=lots"], "train.timesteps"),  # wrong type
        (["world.n_obstacles=-1"], "world.n_obstacles"),  # out of range
        (["eval.episodes=0"], "eval.episodes"),
        (["reward=nope"], "reward"),  # unknown group option
        (["algo.kwargs.n_stepz=5"], "n_stepz"),  # not an SB3 argument
        (["-m", "seed=0,1", "train.n_envs=0"], "train.n_envs"),  # every job of a sweep is checked
        (["tracking.uri=nonsense"], "tracking.uri"),
    ],
)
def test_bad_input_exits_nonzero_with_one_line_and_no_run(tmp_path, args, key):
    uri = uri_of(tmp_path, fresh=True)
    proc = run_cli("uavexp-train", [*args, f"tracking.uri={uri}"] if "tracking.uri" not in args[-1] else args, tmp_path)
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert key in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "mlflow.db").exists() or runs_of(uri) == []


def _wait_for(predicate, timeout: float, what: str) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if predicate():
            return
        time.sleep(0.5)
    raise AssertionError(f"timed out waiting for {what}")


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _signal_after_checkpoint(
    tmp_path: Path, args: list[str], sig: int, sigint_ignored: bool = False
) -> tuple[int, str]:
    """Start training, wait for its first checkpoint, send ``sig``; returns (exit status, stderr).

    ``sigint_ignored`` starts it with SIGINT ignored, as some launchers leave their children.
    """
    proc = subprocess.Popen(
        [str(BIN / "uavexp-train"), *args],
        cwd=tmp_path,
        env=env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_ignore_sigint if sigint_ignored else None,
    )
    try:
        _wait_for(lambda: list(tmp_path.rglob("checkpoints/last.zip")), 120, "a first checkpoint")
        proc.send_signal(sig)  # at once: the runs here have 30 rollouts or more left, seconds even on a fast machine
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


@pytest.mark.parametrize(
    ("sig", "sigint_ignored"),
    [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGINT, True)],
    ids=["SIGINT", "SIGTERM", "SIGINT-inherited-ignored"],
)
def test_interrupt_marks_killed_keeps_checkpoint_and_resume_finishes(tmp_path, sig, sigint_ignored):
    uri = uri_of(tmp_path)
    planned = 16384
    args = [
        *QUICK,
        "train.n_envs=8",  # rollouts of 512 steps: half the updates of QUICK's 4 worlds; 30 left at the checkpoint
        f"train.timesteps={planned}",
        "train.checkpoint_freq=1024",
        "eval.episodes=5",
        "eval.trajectories=0",
        "render.episodes=0",
        f"tracking.uri={uri}",
    ]
    code, err = _signal_after_checkpoint(tmp_path, args, sig, sigint_ignored)
    assert code == 130, err[-2000:]
    (run,) = runs_of(uri)
    assert run.info.status == "KILLED"
    ckpt = next(tmp_path.rglob("checkpoints/last.zip"))
    steps_at_kill = load_model(ckpt).num_timesteps
    assert 0 < steps_at_kill < planned
    if sig != signal.SIGINT or sigint_ignored:
        return  # the resume reads the KILLED run and its checkpoint, whichever signal ended it: resumed once below
    resumed = run_cli("uavexp-train", [f"resume={run.info.run_id}", f"tracking.uri={uri}"], tmp_path)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    (after,) = runs_of(uri)
    assert after.info.run_id == run.info.run_id and after.info.status == "FINISHED"
    final = next(Path(p) for p in tmp_path.rglob("model.zip"))
    assert load_model(final).num_timesteps >= planned
    assert "eval/obstacles_5/completion_rate" in after.data.metrics


def test_hard_kill_leaves_a_loadable_checkpoint_and_the_next_start_marks_the_run_failed(tmp_path):
    uri = uri_of(tmp_path)
    args = [*QUICK, "train.timesteps=200000", "train.checkpoint_freq=512", "eval.trajectories=0", f"tracking.uri={uri}"]
    code, _ = _signal_after_checkpoint(tmp_path, args, signal.SIGKILL)  # no handler runs
    assert code == -signal.SIGKILL
    (run,) = runs_of(uri)
    assert run.info.status == "RUNNING"  # nobody could close it
    assert load_model(next(tmp_path.rglob("checkpoints/last.zip"))).num_timesteps > 0
    nxt = run_cli(
        "uavexp-eval", ["policy=random", "eval.episodes=2", "eval.trajectories=0", f"tracking.uri={uri}"], tmp_path
    )
    assert nxt.returncode == 0, nxt.stderr[-2000:]
    assert f"run {run.info.run_id} was RUNNING but its process is gone" in nxt.stderr
    killed = MlflowClient(uri).get_run(run.info.run_id)
    assert killed.info.status == "FAILED"


@pytest.mark.parametrize(
    "uri",
    ["http://127.0.0.1:9", "sqlite:////proc/version/under-a-file/mlflow.db"],  # nothing listens; a file as a folder
)
def test_an_unusable_store_fails_at_start_in_seconds(tmp_path, uri):
    proc = run_cli("uavexp-train", [*QUICK, f"tracking.uri={uri}"], tmp_path)
    assert proc.returncode == 2 and "tracking.uri" in proc.stderr and "Traceback" not in proc.stderr
    assert "steps/s" not in proc.stdout + proc.stderr  # refused before training started (no progress line)
    assert not list(tmp_path.rglob("checkpoints"))


def test_a_sweep_whose_parent_run_cannot_be_opened_fails_before_any_job(tmp_path):
    """Hydra turns a callback's exception into a warning and launches the jobs anyway: the sweep callback ends
    the command itself, in one line with exit status 2, before any job runs."""
    proc = run_cli("uavexp-train", ["-m", *QUICK, "seed=0,1", "tracking.uri=http://127.0.0.1:9"], tmp_path)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("uavexp-train: error: the sweep cannot open its parent run"), lines
    assert "tracking.uri" in lines[0] and "Launching" not in proc.stdout + proc.stderr
    assert not list(tmp_path.rglob("checkpoints"))
