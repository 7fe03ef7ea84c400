"""Helpers for the runner tests: run the console scripts as real subprocesses on a temporary SQLite store."""

from __future__ import annotations

import contextlib
import functools
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mlflow.tracking import MlflowClient

from uavexp import tracking

BIN = Path(sys.executable).parent
#: A tiny but complete job: a few thousand steps, a small evaluation, one trajectory figure.
QUICK = ["train=quick", "eval=quick", "eval.episodes=12", "eval.trajectories=2", "train.n_envs=4"]


#: What every training run logs, whatever its figures (the concurrency, CLI and distributed tests check them).
TRAIN_ARTIFACTS = frozenset(
    {
        "config.yaml",
        "overrides.txt",
        "model/model.zip",
        "checkpoints/last.zip",
        "eval/episodes.csv",
        "eval/breakdown.csv",
        "eval/breakdown.md",
    }
)


def env() -> dict[str, str]:
    e = dict(os.environ)
    e.pop("HYDRA_FULL_ERROR", None)
    e["PYTHONUNBUFFERED"] = "1"
    return e


def run_cli(script: str, args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN / script), *args], cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout
    )


def uri_of(tmp: Path, fresh: bool = False) -> str:
    """The SQLite store ``tmp/mlflow.db``: a copy of an empty store whose tables are made (MLflow's migrations
    of a new file cost seconds of every command that opens it first), or with ``fresh`` a file that does not
    exist yet, for the tests of a new store's creation."""
    db = tmp / "mlflow.db"
    if not fresh and not db.exists():
        shutil.copyfile(_empty_store(), db)
    return f"sqlite:///{db}"


@functools.lru_cache(maxsize=1)
def _empty_store() -> Path:
    """An empty SQLite store with MLflow's tables, made once per test process."""
    db = Path(tempfile.mkdtemp(prefix="uavexp-empty-store-")) / "mlflow.db"
    tracking.connect(f"sqlite:///{db}").search_experiments()
    return db


@functools.lru_cache(maxsize=64)
def _client(uri: str) -> MlflowClient:
    # The project's connect, once per store: on a new SQLite file it creates MLflow's tables under the same
    # file lock as the jobs, so a test polling a store that a command is creating does not race it (a
    # half-made schema fails the command: "MLflow cannot open this store"); the polls reuse the client.
    return tracking.connect(uri)


def runs_of(uri: str, experiment: str = "uavexp") -> list:
    client = _client(uri)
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


class MlflowServer:
    """A real ``mlflow server`` on 127.0.0.1 and a free port, in its own process group; its log in ``server.log``.

    :meth:`stop` takes the whole group down (the server runs its workers as children) and checks the port
    closed; :meth:`start` brings it back on the same port and store.
    """

    def __init__(self, tmp: Path, backend: str, artifacts: list[str]) -> None:
        self.tmp, self.backend, self.artifacts = tmp, backend, artifacts
        self.url = f"http://127.0.0.1:{free_port()}"
        self.log = open(tmp / "server.log", "a")  # noqa: SIM115 (closed in stop(), after the server)
        self.start()

    @property
    def port(self) -> int:
        return int(self.url.rsplit(":", 1)[1])

    def start(self) -> None:
        if self.log.closed:
            self.log = open(self.tmp / "server.log", "a")  # noqa: SIM115
        cmd = [str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(self.port), "--workers", "1"]
        self.process = subprocess.Popen(
            [*cmd, "--backend-store-uri", self.backend, *self.artifacts],
            cwd=self.tmp,
            # No job-execution consumers (MLflow's GenAI jobs, which uavexp never runs): four fewer processes
            # that each import MLflow, seconds of CPU at every start.
            env={**env(), "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"},
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def port_open(self) -> bool:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            return s.connect_ex(("127.0.0.1", self.port)) == 0

    def log_tail(self) -> str:
        return (self.tmp / "server.log").read_text()[-3000:]

    def wait_healthy(self, timeout: float = 90) -> None:
        t0 = time.time()
        while True:
            assert self.process.poll() is None, self.log_tail()
            assert time.time() - t0 < timeout, f"the mlflow server did not answer in {timeout:.0f} s"
            try:
                with urllib.request.urlopen(f"{self.url}/health", timeout=2) as r:
                    if r.status == 200:
                        return
            except OSError:
                time.sleep(0.3)

    def stop(self, sig: int = signal.SIGTERM) -> None:
        """Take the server down: its whole process group, until nothing listens on its port."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, sig)  # the server and its workers: the group it leads
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout=20)
        t0 = time.time()
        while self.port_open():  # workers of the group may outlive the leader for a moment
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)
            assert time.time() - t0 < 20, f"port {self.port} still open after the server's group was killed"
            time.sleep(0.2)
        self.log.close()


def proxied_server(tmp_path: Path) -> MlflowServer:
    """A started server on a temporary SQLite file with proxied artifacts (uploaded through it)."""
    return MlflowServer(
        tmp_path, f"sqlite:///{tmp_path / 'server.db'}", ["--artifacts-destination", str(tmp_path / "server-artifacts")]
    )


@contextmanager
def mlflow_server(tmp_path: Path) -> Iterator[tuple[str, str]]:
    """A healthy server on a temporary SQLite file with proxied artifacts (uploaded through it): (URL, backend URI)."""
    server = proxied_server(tmp_path)
    try:
        server.wait_healthy()
        yield server.url, server.backend
    finally:
        server.stop()
