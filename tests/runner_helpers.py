"""Helpers for the runner tests: run the console scripts as real subprocesses on a temporary SQLite store."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mlflow.tracking import MlflowClient

BIN = Path(sys.executable).parent
#: A tiny but complete job: a few thousand steps, a small evaluation, one trajectory figure.
QUICK = ["train=quick", "eval=quick", "eval.episodes=12", "eval.trajectories=2", "train.n_envs=4"]


def env() -> dict[str, str]:
    e = dict(os.environ)
    e.pop("HYDRA_FULL_ERROR", None)
    e["PYTHONUNBUFFERED"] = "1"
    return e


def run_cli(script: str, args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN / script), *args], cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout
    )


def uri_of(tmp: Path) -> str:
    return f"sqlite:///{tmp / 'mlflow.db'}"


def runs_of(uri: str, experiment: str = "uavexp") -> list:
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(experiment)
    return [] if exp is None else client.search_runs([exp.experiment_id])


def artifact_paths(client: MlflowClient, run_id: str, path: str = "") -> set[str]:
    out = set()
    for f in client.list_artifacts(run_id, path):
        if f.is_dir:
            out |= artifact_paths(client, run_id, f.path)
        else:
            out.add(f.path)
    return out


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def mlflow_server(tmp_path: Path) -> Iterator[tuple[str, str]]:
    """A local `mlflow server` on 127.0.0.1 and a free port, backed by a temporary SQLite file: (URL, backend URI)."""
    port = free_port()
    backend = f"sqlite:///{tmp_path / 'server.db'}"
    log = open(tmp_path / "server.log", "w")  # noqa: SIM115 (closed below, after the server)
    cmd = [
        str(BIN / "mlflow"),
        "server",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--workers",
        "1",
        "--backend-store-uri",
        backend,
        "--artifacts-destination",
        str(tmp_path / "server-artifacts"),
    ]
    server = subprocess.Popen(
        cmd, cwd=tmp_path, env=env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    url = f"http://127.0.0.1:{port}"
    try:
        t0 = time.time()
        while True:
            assert server.poll() is None, (tmp_path / "server.log").read_text()[-3000:]
            assert time.time() - t0 < 90, "the mlflow server did not answer in 90 s"
            try:
                with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                time.sleep(0.5)
        yield url, backend
    finally:
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGTERM)  # the server and its workers: the group it leads
            try:
                server.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
                server.wait(timeout=20)
        log.close()
