"""A job's records through tracking-server outages: kept on local disk, delivered in order and once."""

from __future__ import annotations

import json
import logging
import os
import pickle
import subprocess
import time
from pathlib import Path

import pytest
from mlflow.entities import Metric
from mlflow.tracking import MlflowClient
from runner_helpers import BIN, artifact_paths, env, proxied_server, uri_of

from uavexp import tracking
from uavexp.cli.jobs import JobRun
from uavexp.tracking.ops import (
    ArtifactOp,
    BatchOp,
    CreateOp,
    ModelOp,
    Operation,
    TerminateOp,
    ViewOp,
    batch_op,
    metrics_op,
)
from uavexp.tracking.runs import HANDLERS
from uavexp.tracking.spool import JOURNAL, Spool, TrackingUnavailable, local_id, read_journal, transient


def _history(client: MlflowClient, run_id: str, key: str) -> list[tuple[int, float]]:
    return sorted((m.step, m.value) for m in client.get_metric_history(run_id, key))


@pytest.mark.parametrize(
    ("message", "want"),
    [
        (
            "API request to http://127.0.0.1:5000/api/2.0/mlflow/runs/log-batch failed with exception "
            "HTTPConnectionPool(host='127.0.0.1', port=5000): Max retries exceeded with url (Caused by "
            "NewConnectionError(': Failed to establish a new connection: [Errno 111] Connection refused'))",
            True,
        ),
        ("API request to ... failed with error code 503 != 200. Response body: 'Service Unavailable'", True),
        ("HTTPConnectionPool(host='127.0.0.1', port=5000): Read timed out. (read timeout=30)", True),
        ("(sqlite3.OperationalError) database is locked", True),
        ("INVALID_PARAMETER_VALUE: Changing param values is not allowed. Param with key='seed'", False),
        ("RESOURCE_DOES_NOT_EXIST: Run 'abc' not found", False),
    ],
)
def test_an_unreachable_store_is_told_from_a_wrong_call(message, want):
    assert transient(RuntimeError(message)) is want


def test_a_store_that_answers_gets_each_record_at_once(tmp_path):
    client = tracking.connect(uri_of(tmp_path))
    run_id = client.create_run(client.create_experiment("s", (tmp_path / "art").as_uri())).info.run_id
    spool = Spool(client, run_id, tmp_path / "spool", limit_s=5)
    spool.submit(metrics_op({"loss": 1.0}, step=1))
    spool.submit(batch_op(params={"seed": 3}, tags={"t": "x"}))
    (tmp_path / "a.txt").write_text("hello")
    spool.submit(ArtifactOp(str(tmp_path / "a.txt"), "files"))
    assert spool.pending == [] and not (tmp_path / "spool" / JOURNAL).exists()
    run = client.get_run(run_id)
    assert run.data.metrics["loss"] == 1.0 and run.data.params["seed"] == "3" and run.data.tags["t"] == "x"
    assert artifact_paths(client, run_id) == {"files/a.txt"}
    with pytest.raises(Exception, match=r"INVALID_PARAMETER_VALUE|Changing param"):
        spool.submit(batch_op(params={"seed": 4}))  # a wrong call is raised, not kept


def test_a_batch_that_may_have_arrived_is_not_logged_twice(tmp_path):
    client = tracking.connect(uri_of(tmp_path))
    run_id = client.create_run(client.create_experiment("s", (tmp_path / "art").as_uri())).info.run_id
    op = metrics_op({"a": 1.0, "b": 2.0}, step=7)
    assert op.metrics is not None
    client.log_batch(run_id, metrics=[Metric("a", 1.0, op.metrics[0][2], 7)])  # the first try got "a" in
    spool = Spool(client, run_id, tmp_path / "spool", limit_s=5)
    op.uncertain = True
    spool.pending = [op]
    spool.flush()
    assert _history(client, run_id, "a") == [(7, 1.0)] and _history(client, run_id, "b") == [(7, 2.0)]


@pytest.mark.slow
def test_an_outage_longer_than_mlflows_retries_loses_and_duplicates_nothing(tmp_path, caplog):
    caplog.set_level(logging.WARNING)
    server = proxied_server(tmp_path)
    try:
        server.wait_healthy()
        client = tracking.connect(server.url)
        run_id = client.create_run(client.create_experiment("outage")).info.run_id
        spool = Spool(client, run_id, tmp_path / "spool", limit_s=120)
        spool.submit(metrics_op({"step_metric": 0.0}, step=0))
        server.stop()
        assert not server.port_open()
        t0 = time.monotonic()
        ckpt = tmp_path / "last.zip"
        for step in (1, 2, 3):
            ckpt.write_text(f"checkpoint {step}")  # overwritten, as the trainer's checkpoint is
            spool.submit(metrics_op({"step_metric": float(step)}, step=step))
            spool.submit(ArtifactOp(str(ckpt), "checkpoints"))
        spool.submit(batch_op(tags={"after": "outage"}))
        # Tries go on, each one giving up after MLflow's own retries (2, backoff 1 s), and nothing is lost.
        while spool._backoff < 8:  # three tries failed (the backoff doubles on each)
            assert time.monotonic() - t0 < 60, "the spool did not try the store again"
            spool.flush(wait=False)
            time.sleep(0.1)
        kept = read_journal(tmp_path / "spool")
        assert len(kept) == len(spool.pending) >= 7 and isinstance(kept[0], BatchOp) and kept[0].metrics
        assert kept[0].metrics[0][3] == 1
        server.start()
        server.wait_healthy()
        spool.close()
        assert spool.pending == [] and not (tmp_path / "spool" / JOURNAL).exists()
        # One line when the store went away, one when it answered again; none per retry of urllib3's.
        said = [r.getMessage() for r in caplog.records]
        assert sum("does not answer" in m for m in said) == 1 and sum("answers again" in m for m in said) == 1, said
        assert not [m for m in said if m.startswith("Retrying (")], said
        assert _history(client, run_id, "step_metric") == [(s, float(s)) for s in range(4)]
        assert client.get_run(run_id).data.tags["after"] == "outage"
        local = tmp_path / "download"
        got = client.download_artifacts(run_id, "checkpoints/last.zip", str(local))
        assert Path(got).read_text() == "checkpoint 3"
    finally:
        server.stop()


@pytest.mark.slow
def test_a_server_that_stays_away_fails_in_one_line_and_sync_delivers_later_a_run_never_created_too(tmp_path):
    server = proxied_server(tmp_path)
    try:
        server.wait_healthy()
        client = tracking.connect(server.url)
        run_id = client.create_run(client.create_experiment("away")).info.run_id
        spool = Spool(client, run_id, tmp_path / "spool", limit_s=3)
        server.stop()
        spool.submit(metrics_op({"m": 1.0}, step=1))
        spool.submit(TerminateOp("FAILED"))
        with pytest.raises(TrackingUnavailable) as caught:
            spool.close()
        message = str(caught.value)
        assert str(tmp_path / "spool") in message and f"uavexp-sync {tmp_path / 'spool'}" in message
        assert "\n" not in message
        assert [type(op) for op in read_journal(tmp_path / "spool")] == [BatchOp, TerminateOp]
        meta = json.loads((tmp_path / "spool" / "spool.json").read_text())
        assert meta == {"run_id": run_id, "tracking_uri": server.url}
        # A run that starts while the store is away: its creation is kept first, under a placeholder id.
        started = time.time()
        job = tracking.open_run(
            client,
            "away",
            "never-created",
            "train",
            params={"seed": 3},
            texts={"config.yaml": "seed: 3\n"},
            parent=run_id,
            spool_dir=tmp_path / "job-spool",
            outage_limit_s=1,
        )
        assert tracking.is_local(job.run_id)
        job.log_metrics({"loss": 0.5}, step=7)
        job.log_completion({0: 1.0})
        with pytest.raises(TrackingUnavailable):
            job.end("FINISHED")
        assert job.ended
        kept = read_journal(tmp_path / "job-spool")
        assert isinstance(kept[0], CreateOp) and kept[-1] == TerminateOp("FINISHED")
        assert json.loads((tmp_path / "job-spool" / "spool.json").read_text())["run_id"] == job.run_id
        server.start()
        server.wait_healthy()
        up = time.time()
        folders = [str(tmp_path / "spool"), str(tmp_path / "job-spool")]
        proc = subprocess.run([str(BIN / "uavexp-sync"), *folders], env=env(), capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        lines = [line for line in proc.stdout.splitlines() if line.startswith("run ")]  # less MLflow's own
        assert len(lines) == 2 and lines[0] == f"run {run_id}: 2 kept records delivered", proc.stdout
        run = client.get_run(run_id)
        assert run.info.status == "FAILED" and _history(client, run_id, "m") == [(1, 1.0)]
        # The run created on delivery: the store's id, everything the job logged, its own start time.
        created = lines[1].split()[1].rstrip(":")
        assert not tracking.is_local(created) and lines[1].endswith(f"{len(kept)} kept records delivered")
        record = client.get_run(created)
        assert record.info.status == "FINISHED" and record.info.run_name == "never-created"
        assert started * 1000 <= record.info.start_time < up * 1000
        assert record.data.params["seed"] == "3" and record.data.tags["mlflow.parentRunId"] == run_id
        assert record.data.tags["uavexp.local_id"] == job.run_id and record.data.tags["uavexp.kind"] == "train"
        assert _history(client, created, "loss") == [(7, 0.5)] and record.data.metrics["completion_0"] == 1.0
        assert artifact_paths(client, created) == {"config.yaml"}
        assert len(client.search_runs([record.info.experiment_id])) == 2  # created once
        again = subprocess.run([str(BIN / "uavexp-sync"), folders[1]], env=env(), capture_output=True)
        assert again.returncode == 2 and b"not a run's kept records" in again.stderr  # delivered: gone
    finally:
        server.stop()


def test_a_kept_creation_that_may_have_arrived_is_not_made_twice(tmp_path):
    """The job's process ended after the store created its run but before its journal said so: the sync finds
    the run by its placeholder id rather than creating another."""
    client = tracking.connect(uri_of(tmp_path))
    placeholder = local_id()
    create = CreateOp("e", "r", {"t": "x"}, start_time=1_000)
    spool = Spool(client, placeholder, tmp_path / "spool", limit_s=5, handlers=HANDLERS)
    spool.pending = [create, metrics_op({"m": 2.0}, step=4)]
    spool.keep()
    assert HANDLERS.create is not None
    first = HANDLERS.create(client, placeholder, create)  # it arrived; the journal was not rewritten
    assert tracking.sync(tmp_path / "spool") == (first, 2)
    exp_id = client.get_experiment_by_name("e").experiment_id
    runs = client.search_runs([exp_id])
    assert [r.info.run_id for r in runs] == [first] and runs[0].data.metrics == {"m": 2.0}
    assert runs[0].info.start_time == 1_000 and runs[0].data.tags["t"] == "x"


class _Flaky:
    """A store that refuses connections until ``up``; what it received in ``got``."""

    def __init__(self, uri: str) -> None:
        self.tracking_uri, self.up, self.got = uri, False, []

    def log_batch(self, run_id, metrics=(), params=(), tags=()):
        if not self.up:
            raise ConnectionError("[Errno 111] Connection refused")
        self.got += [(run_id, m.key) for m in metrics]


def test_one_warning_per_outage_across_the_spools_of_a_process_and_of_a_sweep(tmp_path, caplog, monkeypatch):
    from uavexp.tracking import outage

    caplog.set_level(logging.WARNING)
    now = [0.0]
    store = _Flaky("http://127.0.0.1:1/flaky")
    processes = [{}, {}]  # what each of two processes knows of the store (outage._AWAY)

    def spool(name: str, notes: Path | None = None) -> Spool:
        return Spool(store, name, tmp_path / name, limit_s=5, clock=lambda: now[0], notes=notes)

    def said(word: str) -> int:
        return sum(word in r.getMessage() for r in caplog.records)

    # Two spools of one process (a sweep's jobs under the basic launcher): one warning each way.
    monkeypatch.setattr(outage, "_AWAY", processes[0])
    a, b = spool("a"), spool("b")
    a.submit(metrics_op({"x": 1.0}))
    b.submit(metrics_op({"x": 1.0}))
    assert said("does not answer") == 1 and a.pending and b.pending
    store.up, now[0] = True, 100.0
    b.flush(wait=False)
    a.flush(wait=False)
    assert said("answers again") == 1 and not a.pending and not b.pending
    # Spools of two processes sharing the sweep's notes (joblib, Ray, submitit): the same, between them.
    store.up, notes = False, tmp_path / "sweep" / ".tracking"
    c = spool("c", notes)
    c.submit(metrics_op({"y": 1.0}))
    monkeypatch.setattr(outage, "_AWAY", processes[1])
    d = spool("d", notes)
    d.submit(metrics_op({"y": 1.0}))
    assert said("does not answer") == 2
    store.up, now[0] = True, 200.0
    d.flush(wait=False)
    monkeypatch.setattr(outage, "_AWAY", processes[0])
    c.flush(wait=False)
    assert said("answers again") == 2 and not c.pending and not d.pending
    # A job that gave up in the outage, and one that starts in a new process once the store is back: it says so.
    store.up = False
    monkeypatch.setattr(outage, "_AWAY", processes[1])
    spool("f", notes).submit(metrics_op({"z": 1.0}))
    assert said("does not answer") == 3
    store.up = True
    monkeypatch.setattr(outage, "_AWAY", {})
    g = spool("g", notes)
    g.submit(metrics_op({"w": 1.0}))
    g.submit(metrics_op({"w": 2.0}))
    assert said("answers again") == 3 and said("does not answer") == 3
    assert [key for _, key in store.got] == ["x", "x", "y", "y", "w", "w"]


@pytest.mark.parametrize("bad", ["-1", "0", "abc", "true"])
def test_the_outage_limit_is_a_checked_key(bad):
    from uavexp.cli import compose_typed

    with pytest.raises(ValueError, match=r"tracking\.outage_limit_s"):
        compose_typed([f"tracking.outage_limit_s={bad}"])
    assert compose_typed([]).tracking.outage_limit_s == 300


def test_a_refused_creation_leaves_no_run(tmp_path, monkeypatch):
    """A store that answers and refuses the run (a read-only account): the error is the caller's, and no run is
    left to end (an end would be sent for a run that does not exist)."""
    from uavexp.tracking import runs

    def refuse(*args):
        raise ValueError("invalid tracking.uri=...: user 'reader' lacks the permission to write runs")

    monkeypatch.setattr(runs, "_experiment_of_new_run", refuse)
    monkeypatch.setattr(runs, "provenance_tags", dict)  # its git call: a process, which the fast tier has none of
    client = tracking.connect(uri_of(tmp_path))
    into = JobRun()
    with pytest.raises(ValueError, match="lacks the permission"):
        into.started(tracking.open_run(client, "e", "r", "train", spool_dir=tmp_path / "spool"))
    assert into.logger is None and into.end("FAILED") is None
    assert read_journal(tmp_path / "spool") == []  # nothing kept for a later sync either


# ------------------------------------------------------------------------------------------ typed operations
#: Journal lines as spools of earlier versions wrote them (operations as dicts keyed by "kind"), one per kind.
OLD_LINES = [
    '{"kind": "create", "experiment": "e", "description": null, "run_name": "r", "tags": {"t": "x"}, '
    '"start_time": 1000, "uncertain": true}',
    '{"kind": "batch", "metrics": [["loss", 0.5, 1700000000000, 7]]}',
    '{"kind": "batch", "params": [["seed", "3"]], "tags": [["t", "y"]]}',
    '{"kind": "artifact", "path": "/spool/files/00001-1/a.txt", "artifact_path": "files", "kept": true}',
    '{"kind": "view", "counts": [0, 5]}',
    '{"kind": "model", "zip": "/spool/files/00003-2/model.zip", "observations": "/spool/files/00003-2/input_example'
    '.npy", "files": ["zip", "observations"], "kept": true, "uncertain": true}',
    '{"kind": "terminate", "status": "FINISHED"}',
]


def test_every_operation_reads_and_writes_the_journal_lines_of_earlier_versions():
    ops = [Operation.from_json(line) for line in OLD_LINES]
    assert [type(op) for op in ops] == [CreateOp, BatchOp, BatchOp, ArtifactOp, ViewOp, ModelOp, TerminateOp]
    create, metrics, params, artifact, view, model, end = ops
    assert create == CreateOp("e", "r", {"t": "x"}, start_time=1000, uncertain=True)
    assert metrics.metrics == [("loss", 0.5, 1700000000000, 7)] and metrics.params is None
    assert params.params == [("seed", "3")] and params.tags == [("t", "y")] and params.metrics is None
    assert artifact.kept and artifact.files() == {"path": "/spool/files/00001-1/a.txt"}
    assert view.counts == [0, 5] and view.experiment_id is None
    assert model.uncertain and set(model.files()) == {"zip", "observations"}
    assert end == TerminateOp("FINISHED")
    # Written back: the same objects, key for key (a spool of either version reads the other's journal).
    assert [json.loads(op.to_json()) for op in ops] == [json.loads(line) for line in OLD_LINES]
    assert metrics_op({"x": 1.0}).to_dict().keys() == {"kind", "metrics"}
    with pytest.raises(ValueError, match="unknown tracking operation 'rename'"):
        Operation.from_json('{"kind": "rename"}')


def test_a_journal_kept_by_an_earlier_version_is_delivered_by_sync(tmp_path):
    """A spool folder as an earlier version kept it (dict operations, written by hand here): uavexp-sync's
    function delivers it, a creation, params and tags, metrics, a file, the view and the end."""
    client = tracking.connect(uri_of(tmp_path))
    folder, placeholder = tmp_path / "spool", local_id()
    (folder / "files" / "00003-1").mkdir(parents=True)
    (folder / "files" / "00003-1" / "note.txt").write_text("kept")
    lines = [
        {"kind": "create", "experiment": "old", "description": None, "run_name": "r", "tags": {"t": "x"},
         "start_time": 2_000},
        {"kind": "batch", "params": [["seed", "3"]], "tags": [["t2", "y"]]},
        {"kind": "batch", "metrics": [["loss", 0.25, 1_700_000_000_000, 4]]},
        {"kind": "artifact", "path": str(folder / "files" / "00003-1" / "note.txt"), "artifact_path": "notes",
         "kept": True},
        {"kind": "view", "counts": [0, 20]},
        {"kind": "terminate", "status": "FINISHED"},
    ]  # fmt: skip
    (folder / JOURNAL).write_text("".join(json.dumps(line) + "\n" for line in lines))
    (folder / "spool.json").write_text(json.dumps({"run_id": placeholder, "tracking_uri": client.tracking_uri}))
    run_id, n = tracking.sync(folder)
    assert n == 6 and not tracking.is_local(run_id)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.info.start_time == 2_000 and run.info.run_name == "r"
    assert run.data.params == {"seed": "3"} and run.data.tags["t2"] == "y" and run.data.tags["t"] == "x"
    assert _history(client, run_id, "loss") == [(4, 0.25)] and artifact_paths(client, run_id) == {"notes/note.txt"}
    assert not (folder / JOURNAL).exists()


def test_a_kept_file_is_copied_into_the_spool_and_its_op_points_there(tmp_path):
    store = _Flaky("http://127.0.0.1:1/flaky")
    spool = Spool(store, "r", tmp_path / "spool", limit_s=5)
    spool.submit(metrics_op({"x": 1.0}))  # the store is away: kept, and what follows too
    (tmp_path / "model.zip").write_text("zip")
    (tmp_path / "obs.npy").write_text("obs")
    spool.submit(ModelOp(str(tmp_path / "model.zip"), str(tmp_path / "obs.npy")))
    (tmp_path / "model.zip").unlink()  # the job may remove its files once they are submitted
    kept = read_journal(tmp_path / "spool")
    assert isinstance(kept[1], ModelOp) and kept[1].kept
    assert all(Path(p).is_file() and Path(p).is_relative_to(tmp_path / "spool") for p in kept[1].files().values())
    assert Path(kept[1].zip).read_text() == "zip"
    assert ViewOp([0], experiment_id="3").to_dict() == {"kind": "view", "counts": [0], "experiment_id": "3"}


# ------------------------------------------------------------------------------------------ the run logger
def _logger(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tracking.RunLogger:
    from uavexp.tracking import runs

    monkeypatch.setattr(runs, "provenance_tags", dict)  # its git call: a process, which the fast tier has none of
    client = tracking.connect(uri_of(tmp_path))
    return tracking.open_run(client, "logger", "r", "eval", spool_dir=tmp_path / "spool")


def test_a_forked_worker_cannot_write_to_its_parents_run(tmp_path, monkeypatch):
    run = _logger(tmp_path, monkeypatch)
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: every use is refused, and nothing reaches the store
        try:
            said = []
            for use in (lambda: run.log_metrics({"child": 1.0}), lambda: run.end("FAILED"), lambda: run.run_id):
                try:
                    use()
                    said.append("allowed")
                except RuntimeError as e:
                    said.append(str(e))
            os.write(write, json.dumps(said).encode())
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read) as pipe:
        said = json.loads(pipe.read())
    os.waitpid(pid, 0)
    assert len(said) == 3 and all(
        m.startswith(f"run {run.run_id} belongs to process {os.getpid()}: process ") and "forked" in m for m in said
    ), said
    run.log_metrics({"parent": 1.0})  # the parent's own use goes on
    client = tracking.connect(uri_of(tmp_path))
    assert run.end("FINISHED") == run.run_id and client.get_run(run.run_id).data.metrics == {"parent": 1.0}


def test_a_run_logger_cannot_be_pickled_for_a_spawned_worker(tmp_path, monkeypatch):
    run = _logger(tmp_path, monkeypatch)
    with pytest.raises(TypeError, match=rf"run {run.run_id} is logged to by process {os.getpid()} only"):
        pickle.dumps(run)
    run.end("FINISHED")
    with pytest.raises(RuntimeError, match="has ended"):
        run.log_metrics({"late": 1.0})
    into = JobRun()
    into.started(run)
    assert into.end("FAILED") is None and into.abandon("FAILED") is None  # ended already: nothing more
