"""Long sweeps survive faults: a tracking server that goes away and comes back, one that never comes back,
a sweep killed with SIGKILL and resumed. Real processes and a real ``mlflow server`` on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient
from runner_helpers import BIN, QUICK, TRAIN_ARTIFACTS, artifact_paths, env, proxied_server, run_cli, runs_of, uri_of

from uavexp import tracking
from uavexp.runtime import alive
from uavexp.tracking.ops import ArtifactOp, BatchOp, CreateOp, Operation, TerminateOp
from uavexp.tracking.spool import JOURNAL, read_journal

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e

#: Small jobs that checkpoint and log often, so that a fault lands in the middle of one.
#: A small job; its replays are not what these tests check (they cost a tenth of each job).
JOB = [*QUICK, "train.n_envs=2", "train.torch_threads=1", "eval.episodes=4", "eval.trajectories=0", "render.episodes=0"]
KIND = "uavexp.kind"


def _start(args: list[str], cwd: Path) -> subprocess.Popen:
    """``uavexp-train ARGS`` in its own process group (so that a SIGKILL takes all of it)."""
    return subprocess.Popen(
        [str(BIN / "uavexp-train"), *args],
        cwd=cwd,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _start_logged(args: list[str], cwd: Path) -> subprocess.Popen:
    """``uavexp-train ARGS`` in its own process group, its output in ``cwd/stdout.txt`` and ``cwd/stderr.txt``
    (files, not pipes: a test that waits on an event never blocks the command on a full pipe)."""
    with open(cwd / "stdout.txt", "w") as out, open(cwd / "stderr.txt", "w") as err:
        proc = subprocess.Popen(
            [str(BIN / "uavexp-train"), *args], cwd=cwd, env=env(), stdout=out, stderr=err, start_new_session=True
        )
    proc.work = cwd  # type: ignore[attr-defined]
    return proc


def _output(cwd: Path) -> tuple[str, str]:
    return (cwd / "stdout.txt").read_text(), (cwd / "stderr.txt").read_text()


def _wait_for(what: str, check, timeout: float = 180.0, proc: subprocess.Popen | None = None):
    t0 = time.time()
    while True:
        got = check()
        if got:
            return got
        if proc is not None and proc.poll() is not None:
            said = proc.stderr.read() if proc.stderr is not None else _output(proc.work)[1]
            raise AssertionError(f"the command ended (exit {proc.returncode}) before {what}: {said[-3000:]}")
        assert time.time() - t0 < timeout, f"no {what} after {timeout:.0f} s"
        time.sleep(0.2)


def _kept(folder: Path) -> list[Operation]:
    return read_journal(folder) if folder.is_dir() else []


def _sweep_dir(work: Path) -> Path | None:
    return next(iter(sorted(work.glob("outputs/multirun/*/*"))), None)


def _children(uri: str) -> list:
    return sorted((r for r in runs_of(uri) if r.data.tags.get(KIND) == "train"), key=lambda r: r.info.start_time)


def _complete(client: MlflowClient, run) -> None:
    """A training run with everything it logs."""
    assert run.info.status == "FINISHED", (run.info.run_name, run.info.status)
    arts = artifact_paths(client, run.info.run_id)
    assert arts >= TRAIN_ARTIFACTS, sorted(TRAIN_ARTIFACTS - arts)
    assert {"eval/mean_completion_rate", "time/total_timesteps", "train/wall_time_s"} <= set(run.data.metrics)


@pytest.mark.slow
def test_a_sweep_goes_on_through_a_server_outage_longer_than_mlflows_retries(tmp_path):
    server = proxied_server(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    try:
        server.wait_healthy()
        args = ["-m", *JOB, "train.timesteps=2048", "seed=0,1", f"tracking.uri={server.url}"]
        proc = _start([*args, "tracking.outage_limit_s=180"], work)
        first = _wait_for("a first job's run", lambda: _children(server.backend), proc=proc)[0]
        server.stop()  # the whole process group, and its port checked closed
        down = time.time()
        assert not server.port_open()
        # A record kept: a call gave up after MLflow's own retries (2), and the job went on without it.
        sweep = _wait_for("the sweep's directory", lambda: _sweep_dir(work), proc=proc)
        spooled = _wait_for("a record kept", lambda: _kept(sweep / "0" / "tracking-spool"), proc=proc)
        assert not isinstance(spooled[0], CreateOp) and proc.poll() is None  # the sweep waits the outage out
        server.start()
        server.wait_healthy()
        up = time.time()
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-3000:]
        client = MlflowClient(server.url)
        runs = runs_of(server.backend)
        parents = [r for r in runs if r.data.tags.get(KIND) == "sweep"]
        children = _children(server.backend)
        assert len(parents) == 1 and parents[0].info.status == "FINISHED" and len(children) == 2
        for child in children:
            _complete(client, child)
            assert child.data.tags["mlflow.parentRunId"] == parents[0].info.run_id
        # the first job trained on while the server was away: metrics stamped in the outage, each step once
        history = client.get_metric_history(first.info.run_id, "time/total_timesteps")
        assert any(down * 1000 < m.timestamp < up * 1000 for m in history), "no record made during the outage"
        steps = [m.step for m in history]
        assert len(steps) == len(set(steps)), "a metric was delivered twice"
        assert not (sweep / "0" / "tracking-spool" / JOURNAL).exists()  # all delivered
    finally:
        server.stop()


@pytest.mark.slow
def test_a_server_that_never_returns_fails_the_job_in_one_line_and_keeps_its_records(tmp_path):
    server = proxied_server(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    try:
        server.wait_healthy()
        args = [*JOB, "train.timesteps=2048", f"tracking.uri={server.url}", "tracking.outage_limit_s=3"]
        proc = _start(args, work)
        run = _wait_for("the job's run", lambda: _children(server.backend), proc=proc)[0]
        server.stop()
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 1, err[-3000:]
        lines = [line for line in err.splitlines() if line.startswith("uavexp-train:")]
        assert len(lines) == 1 and "did not answer" in lines[0] and "uavexp-sync " in lines[0], err[-3000:]
        assert "Traceback" not in err
        folder = Path(lines[0].rsplit("uavexp-sync ", 1)[1].split(";")[0].strip())
        kept = read_journal(folder)
        assert kept[-1] == TerminateOp("FINISHED")  # it completed: the sync ends it so
        # The job did not stop for the store: it trained to its end, checkpointed and evaluated, all kept.
        metrics = {m[0] for op in kept if isinstance(op, BatchOp) for m in op.metrics or []}
        assert {"train/wall_time_s", "eval/mean_completion_rate"} <= metrics, sorted(metrics)
        assert any(isinstance(op, ArtifactOp) and op.path.endswith("last.zip") for op in kept)
        assert next(work.rglob("last.zip")).is_file()  # the local checkpoint too
        # The server back: uavexp-sync delivers the records, the run's end included.
        server.start()
        server.wait_healthy()
        sync = subprocess.run([str(BIN / "uavexp-sync"), str(folder)], env=env(), capture_output=True, text=True)
        assert sync.returncode == 0, sync.stderr
        client = MlflowClient(server.url)
        record = client.get_run(run.info.run_id)
        assert record.info.status == "FINISHED" and "eval/mean_completion_rate" in record.data.metrics
        assert "checkpoints/last.zip" in artifact_paths(client, run.info.run_id)
    finally:
        server.stop()


def killed_sweep_resumes(
    cwd: Path,
    uri: str,
    sweep: list[str],
    jobs: int,
    kill: Callable[[int], None],
    refusal: bool = False,
    jobs_end: str = "",
) -> None:
    """Sweep ``sweep`` (``-m ...``, ending in ``tracking.uri={uri}``, ``jobs`` jobs) killed by ``kill(driver's
    pid)`` once a job finished and another checkpointed: no process trains on; the next start on the store finds
    the dead runs FAILED (with ``jobs_end``, the killed jobs ended their runs so themselves, the driver's run
    is found FAILED); with ``refusal``, ``resume=<parent>`` with other overrides is refused (the driver's
    check before it launches anything, the same for every launcher: one caller checks it); with the same ones
    it finishes the sweep: each job FINISHED once, the finished ones not rerun, the killed ones from their
    checkpoint."""
    proc = _start(sweep, cwd)

    def a_job_done_and_one_checkpointed():
        children = _children(uri)
        done = [c for c in children if c.info.status == "FINISHED"]
        busy = [c for c in children if "uavexp.checkpoint_steps" in c.data.tags and c.info.status == "RUNNING"]
        return (done, busy) if done and busy and len(done) < jobs else None

    wanted = "a finished job and a checkpointed running one"
    finished, killed = _wait_for(wanted, a_job_done_and_one_checkpointed, 300, proc)
    kill(proc.pid)
    proc.wait(timeout=30)
    # No process trains on: each killed job's process (its run's process tags) ends, and nobody ends its run.
    pids = {int(k.data.tags["uavexp.pid"]) for k in killed}
    _wait_for("the killed jobs' processes to end", lambda: not any(alive(p) for p in pids), 60)
    client = MlflowClient(uri)
    parent = next(r for r in runs_of(uri) if r.data.tags.get(KIND) == "sweep")
    assert parent.info.status == "RUNNING"
    assert client.get_run(killed[0].info.run_id).info.status == (jobs_end or "RUNNING")

    # Another start on the store finds the dead driver's runs.
    probe = run_cli("uavexp-eval", ["policy=random", "eval=quick", "eval.episodes=2", f"tracking.uri={uri}"], cwd)
    assert probe.returncode == 0, probe.stderr[-2000:]
    assert client.get_run(parent.info.run_id).info.status == "FAILED"
    assert {client.get_run(k.info.run_id).info.status for k in killed} == {jobs_end or "FAILED"}

    if refusal:  # other overrides than the sweep's: refused in one line
        refused = run_cli("uavexp-train", [*sweep, "seed=7", f"resume={parent.info.run_id}"], cwd)
        assert refused.returncode == 2 and "give the same ones" in refused.stderr, refused.stderr[-2000:]
        assert "Traceback" not in refused.stderr

    resumed = run_cli("uavexp-train", [*sweep, f"resume={parent.info.run_id}"], cwd, timeout=400)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    # What the jobs said: in the command's stderr, or in submitit's job logs.
    said = resumed.stderr + "".join(p.read_text() for p in cwd.glob("outputs/multirun/*/*/.submitit/*/*.err"))
    for f in finished:
        assert "skipped, finished in run " + f.info.run_id in said, said[-3000:]
    children = _children(uri)
    assert len(children) == jobs, [(c.info.run_name, c.info.status) for c in children]  # no job ran twice
    for child in children:
        _complete(client, child)
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
    by_id = {c.info.run_id: c for c in children}
    for f in finished:
        assert by_id[f.info.run_id].info.end_time == f.info.end_time  # not rerun
    for k in killed:
        continued = by_id[k.info.run_id]
        assert "uavexp.resumed_in" in continued.data.tags  # in its own run, from its checkpoint
        steps = [m.step for m in client.get_metric_history(continued.info.run_id, "time/total_timesteps")]
        ckpt, total = int(k.data.tags["uavexp.checkpoint_steps"]), int(k.data.params["train.timesteps"])
        redone = {s for s in steps if steps.count(s) > 1}  # what ran again: only steps after the checkpoint
        assert ckpt >= 2048 and all(s > ckpt for s in redone) and max(steps) >= total, (ckpt, sorted(redone))
    assert client.get_run(parent.info.run_id).info.status == "FINISHED"


def _kill_group(pid: int) -> None:
    """SIGKILL to the command's process group: the driver and every process it started (a terminal's job, a
    supervisor stopping a service)."""
    os.killpg(pid, signal.SIGKILL)


@pytest.mark.slow
@pytest.mark.parametrize(
    "launcher", [[], ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]], ids=["basic", "joblib"]
)
def test_a_killed_sweep_is_found_dead_and_resumes_without_rerunning_finished_jobs(tmp_path, launcher):
    """A short job, a long one and a short one: the first finishes while the second trains, which is killed
    after its checkpoint; the third has not started (one job at a time) or is running or done (two at once).
    One job at a time starts the long one after the first's end, so 8192 steps outlast its first checkpoint;
    two at once start both together, and the long one must outlast the short one's end (12288).

    One job at a time: SIGKILL to the command's process group. Two at once (joblib): SIGTERM to the driver
    alone (``kill PID``), whose loky workers are left; each sees its driver gone, checkpoints, ends its run
    KILLED and exits (runtime.driver_watched) instead of training on."""
    uri = uri_of(tmp_path)
    long = 12288 if launcher else 8192
    sweep = ["-m", *JOB, f"train.timesteps=2048,{long},1024", "train.checkpoint_freq=2048", *launcher]
    if launcher:
        term = lambda pid: os.kill(pid, signal.SIGTERM)  # noqa: E731
        killed_sweep_resumes(tmp_path, uri, [*sweep, f"tracking.uri={uri}"], 3, term, jobs_end="KILLED")
    else:
        killed_sweep_resumes(tmp_path, uri, [*sweep, f"tracking.uri={uri}"], 3, _kill_group, refusal=True)


@pytest.mark.slow
def test_a_killed_submitit_local_sweep_leaves_no_job_training_and_resumes(tmp_path):
    """submitit's local jobs (a controller and its task, children of the driver) end with the driver's process
    group; the short job finishes before the long one is killed."""
    uri = uri_of(tmp_path)
    sweep = ["-m", *JOB, "train.timesteps=2048,8192", "train.checkpoint_freq=2048", "hydra/launcher=submitit_local"]
    killed_sweep_resumes(tmp_path, uri, [*sweep, f"tracking.uri={uri}"], 2, _kill_group)


@pytest.mark.slow
def test_a_sweep_goes_on_past_a_job_whose_server_stays_away_and_a_job_started_in_the_outage_spools_from_its_start(
    tmp_path,
):
    """Job 0 loses the server mid-training and gives up 3 s after its end; job 1 starts with the server still
    away (its run's creation kept first in its spool), the server comes back while it trains, and its run
    arrives whole. The driver compares what finished, then exits 1 in one line naming job 0's spool."""
    server = proxied_server(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    try:
        server.wait_healthy()
        # One swept key: job 0's end waits 3 s for the server, job 1's up to 120 s.
        args = ["-m", *JOB, "train.timesteps=2048", "tracking.outage_limit_s=3,120", f"tracking.uri={server.url}"]
        proc = _start_logged(args, work)
        first = _wait_for("job 0's run", lambda: _children(server.backend), proc=proc)[0]
        server.stop()
        down = time.time()
        sweep = _wait_for("the sweep's directory", lambda: _sweep_dir(work), proc=proc)
        note = sweep / ".tracking" / "undelivered-0.json"
        _wait_for("job 0 to give up", note.is_file, timeout=120, proc=proc)
        creation = _wait_for("job 1's kept creation", lambda: _kept(sweep / "1" / "tracking-spool"), proc=proc)[0]
        assert isinstance(creation, CreateOp) and creation.tags["mlflow.parentRunId"], creation
        server.start()
        server.wait_healthy()
        up = time.time()
        assert proc.wait(timeout=240) == 1, _output(work)[1][-3000:]
        out, err = _output(work)
        said = out + err
        # One line when the store went away and one when it answered, across both jobs; none per retry.
        assert said.count("does not answer") == 1 and said.count("answers again") == 1, said[-4000:]
        assert "Retrying (" not in said and "Traceback" not in err, err[-3000:]
        job_lines = [line for line in err.splitlines() if "did not answer" in line]
        assert len(job_lines) == 1 and job_lines[0].startswith("uavexp-train: the tracking store"), err[-3000:]
        last = err.strip().splitlines()[-1]
        folder = sweep / "0" / "tracking-spool"
        assert last.startswith("uavexp-train: 1 job of the sweep (0) kept records") and last.endswith(
            f"uavexp-sync {folder}"
        ), last
        client = MlflowClient(server.url)
        parents = [r for r in runs_of(server.backend) if r.data.tags.get(KIND) == "sweep"]
        assert len(parents) == 1 and parents[0].info.status == "FINISHED"
        assert "report/report.md" in artifact_paths(client, parents[0].info.run_id)  # what finished, compared
        children = _children(server.backend)
        assert len(children) == 2, [(c.info.run_name, c.info.status) for c in children]
        second = next(c for c in children if c.info.run_id != first.info.run_id)
        # Job 1 started in the outage: created on delivery, with its own start time, and whole.
        _complete(client, second)
        assert second.data.tags["mlflow.parentRunId"] == parents[0].info.run_id
        assert second.data.tags["uavexp.local_id"].startswith("local-")
        assert down * 1000 < second.info.start_time < up * 1000
        history = client.get_metric_history(second.info.run_id, "time/total_timesteps")
        assert any(m.timestamp < up * 1000 for m in history), "no record of job 1 made while the server was away"
        assert len({m.step for m in history}) == len(history), "a metric was delivered twice"
        # Job 0 stays RUNNING until its records are delivered; the sync (uavexp-sync's) ends it as it ended.
        assert client.get_run(first.info.run_id).info.status == "RUNNING"
        assert tracking.sync(folder)[0] == first.info.run_id
        _complete(client, client.get_run(first.info.run_id))
    finally:
        server.stop()
