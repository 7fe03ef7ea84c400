"""A job's records through tracking-server outages: kept on local disk, delivered in order and once."""

from __future__ import annotations

import json
import logging
import subprocess
import time
from pathlib import Path

import pytest
from mlflow.entities import Metric
from mlflow.tracking import MlflowClient
from runner_helpers import BIN, artifact_paths, env, proxied_server

from uavexp import tracking
from uavexp.tracking.spool import JOURNAL, Spool, TrackingUnavailable, batch_op, metrics_op, read_journal, transient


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
    client = tracking.connect(f"sqlite:///{tmp_path / 'mlflow.db'}")
    run_id = client.create_run(client.create_experiment("s", (tmp_path / "art").as_uri())).info.run_id
    spool = Spool(client, run_id, tmp_path / "spool", limit_s=5)
    spool.submit(metrics_op({"loss": 1.0}, step=1))
    spool.submit(batch_op(params={"seed": 3}, tags={"t": "x"}))
    (tmp_path / "a.txt").write_text("hello")
    spool.submit({"kind": "artifact", "path": str(tmp_path / "a.txt"), "artifact_path": "files"})
    assert spool.pending == [] and not (tmp_path / "spool" / JOURNAL).exists()
    run = client.get_run(run_id)
    assert run.data.metrics["loss"] == 1.0 and run.data.params["seed"] == "3" and run.data.tags["t"] == "x"
    assert artifact_paths(client, run_id) == {"files/a.txt"}
    with pytest.raises(Exception, match=r"INVALID_PARAMETER_VALUE|Changing param"):
        spool.submit(batch_op(params={"seed": 4}))  # a wrong call is raised, not kept


def test_a_batch_that_may_have_arrived_is_not_logged_twice(tmp_path):
    client = tracking.connect(f"sqlite:///{tmp_path / 'mlflow.db'}")
    run_id = client.create_run(client.create_experiment("s", (tmp_path / "art").as_uri())).info.run_id
    op = metrics_op({"a": 1.0, "b": 2.0}, step=7)
    client.log_batch(run_id, metrics=[Metric("a", 1.0, op["metrics"][0][2], 7)])  # the first try got "a" in
    spool = Spool(client, run_id, tmp_path / "spool", limit_s=5)
    spool.pending = [{**op, "uncertain": True}]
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
            spool.submit({"kind": "artifact", "path": str(ckpt), "artifact_path": "checkpoints"})
        spool.submit(batch_op(tags={"after": "outage"}))
        # MLflow's own retries (2, backoff 1 s) are spent many times over by now, and nothing was lost.
        time.sleep(max(0.0, 15 - (time.monotonic() - t0)))
        kept = read_journal(tmp_path / "spool")
        assert len(kept) == len(spool.pending) >= 7 and kept[0]["metrics"][0][3] == 1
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
def test_a_server_that_stays_away_fails_in_one_line_and_sync_delivers_later(tmp_path):
    server = proxied_server(tmp_path)
    try:
        server.wait_healthy()
        client = tracking.connect(server.url)
        run_id = client.create_run(client.create_experiment("away")).info.run_id
        spool = Spool(client, run_id, tmp_path / "spool", limit_s=3)
        server.stop()
        spool.submit(metrics_op({"m": 1.0}, step=1))
        spool.submit({"kind": "terminate", "status": "FAILED"})
        with pytest.raises(TrackingUnavailable) as caught:
            spool.close()
        message = str(caught.value)
        assert str(tmp_path / "spool") in message and f"uavexp-sync {tmp_path / 'spool'}" in message
        assert "\n" not in message
        assert [op["kind"] for op in read_journal(tmp_path / "spool")] == ["batch", "terminate"]
        meta = json.loads((tmp_path / "spool" / "spool.json").read_text())
        assert meta == {"run_id": run_id, "tracking_uri": server.url}
        server.start()
        server.wait_healthy()
        proc = subprocess.run(
            [str(BIN / "uavexp-sync"), str(tmp_path / "spool")], env=env(), capture_output=True, text=True
        )
        assert proc.returncode == 0, proc.stderr
        assert "2 kept records delivered" in proc.stdout
        run = client.get_run(run_id)
        assert run.info.status == "FAILED" and _history(client, run_id, "m") == [(1, 1.0)]
        again = subprocess.run([str(BIN / "uavexp-sync"), str(tmp_path / "spool")], env=env(), capture_output=True)
        assert again.returncode == 2 and b"not a run's kept records" in again.stderr  # delivered: gone
    finally:
        server.stop()


@pytest.mark.parametrize("bad", ["-1", "0", "abc", "true"])
def test_the_outage_limit_is_a_checked_key(bad):
    from uavexp.cli import compose_typed

    with pytest.raises(ValueError, match=r"tracking\.outage_limit_s"):
        compose_typed([f"tracking.outage_limit_s={bad}"])
    assert compose_typed([]).tracking.outage_limit_s == 300
