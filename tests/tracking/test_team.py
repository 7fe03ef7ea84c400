"""The team server (``tracking=team``): a real ``mlflow server`` with MLflow's basic-auth app, on a PostgreSQL
cluster that the module starts itself (tests/pg_helpers.py), its artifacts in a folder that it serves.

One server for the module, three accounts made through its REST API: the admin (from the server's
``basic_auth.ini``), a writer (EDIT on the team's experiment) and a reader (the server's default permission,
READ). Jobs log in only through MLflow's environment variables; the tests check that a writer's job lands in
PostgreSQL and the served folder with no password in anything it wrote, and that a wrong login, a read-only
account and a URI with a login each fail before training, in one line, exit 2, leaving no run.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import secrets
import signal
import subprocess
import time
import urllib.error
import urllib.request
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from pg_helpers import Postgres, pg_bin
from runner_helpers import BIN, QUICK, TRAIN_ARTIFACTS, MlflowServer, artifact_paths, env

# One worker of ``--dist loadgroup`` takes the module: one PostgreSQL and one server for its tests.
pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.xdist_group("team_server")]

EXPERIMENT = "uavexp"
#: A quick job, lighter still: the module shares two cores with whatever else runs.
JOB = [*QUICK, "train.n_envs=2", "train.torch_threads=1", "eval.trajectories=0", "tracking=team"]


@dataclass(frozen=True)
class Account:
    username: str
    password: str

    def secrets(self) -> list[bytes]:
        """What would betray the password: itself, and the Basic authorization header's token."""
        token = base64.b64encode(f"{self.username}:{self.password}".encode())
        return [self.password.encode(), token]


@dataclass(frozen=True)
class Team:
    url: str
    pg: Postgres
    artifacts: Path
    admin: Account
    writer: Account
    reader: Account
    experiment_id: str


def _require(found: object, what: str) -> None:
    """Skip without ``what`` on a developer's machine; fail in CI, whose .ci/run installs it."""
    if found:
        return
    message = f"{what} is missing: .ci/run installs it (`pip install -e '.[team]'`, Debian's postgresql)"
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


def api(url: str, who: Account, method: str, path: str, body: dict | None = None) -> tuple[int, dict]:
    """A REST call to the server as ``who``: (HTTP status, JSON answer or {"text": ...})."""
    token = base64.b64encode(f"{who.username}:{who.password}".encode()).decode()
    request = urllib.request.Request(
        url + path,
        method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Content-Type": "application/json", "Authorization": f"Basic {token}"},
    )
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            status, text = response.status, response.read().decode()
    except urllib.error.HTTPError as e:
        status, text = e.code, e.read().decode()
    try:
        return status, json.loads(text) if text.strip() else {}
    except ValueError:
        return status, {"text": text}


def _ok(answer: tuple[int, dict]) -> dict:
    status, body = answer
    assert status == 200, answer
    return body


@contextlib.contextmanager
def logged_in(who: Account) -> Iterator[None]:
    """This process's MLflow calls as ``who`` (MLflow reads the variables on each request)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_USERNAME", who.username)
        mp.setenv("MLFLOW_TRACKING_PASSWORD", who.password)
        yield


@pytest.fixture(scope="module")
def team(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Team]:
    bin_dir = pg_bin()
    _require(bin_dir, "PostgreSQL's server binaries (initdb)")
    try:
        import flask_wtf  # noqa: F401  (mlflow[auth])
        import psycopg2  # noqa: F401
    except ImportError as e:
        _require(False, f"the `team` extra ({e.name})")
    assert bin_dir is not None
    tmp = tmp_path_factory.mktemp("team")
    pg = Postgres(bin_dir)
    server = None
    try:
        pg.create_database("mlflow")
        pg.create_database("mlflow_auth")
        admin = Account("admin", secrets.token_urlsafe(18))
        ini = tmp / "basic_auth.ini"
        ini.write_text(
            "[mlflow]\n"
            "default_permission = READ\n"
            f"database_uri = {pg.url('mlflow_auth')}\n"
            f"admin_username = {admin.username}\n"
            f"admin_password = {admin.password}\n"
            "authorization_function = mlflow.server.auth:authenticate_request_basic_auth\n"
            # A login's check (PBKDF2) once a minute per account rather than on every request of a job.
            "auth_cache_ttl_seconds = 60\n"
        )
        artifacts = tmp / "artifacts"
        with pytest.MonkeyPatch.context() as mp:  # the server's environment, read when it starts
            mp.setenv("MLFLOW_AUTH_CONFIG_PATH", str(ini))
            mp.setenv("MLFLOW_FLASK_SERVER_SECRET_KEY", secrets.token_hex(16))  # the auth app's CSRF key
            for name in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD", "MLFLOW_TRACKING_URI"):
                mp.delenv(name, raising=False)
            flags = ["--app-name", "basic-auth", "--artifacts-destination", str(artifacts), "--serve-artifacts"]
            server = MlflowServer(tmp, pg.url("mlflow"), flags)
        server.wait_healthy(timeout=180)
        writer = Account("writer", secrets.token_urlsafe(18))
        reader = Account("reader", secrets.token_urlsafe(18))
        # The accounts and the team's study as docs/scaling_out.md makes them: the admin creates both accounts
        # and the experiment, and grants the writer EDIT on it; the reader keeps the default, READ.
        from mlflow.server import get_app_client
        from mlflow.tracking import MlflowClient

        with logged_in(admin):
            auth = get_app_client("basic-auth", tracking_uri=server.url)
            for who in (writer, reader):
                auth.create_user(who.username, who.password)
            exp_id = MlflowClient(server.url).create_experiment(EXPERIMENT)
            auth.grant_user_permission(writer.username, "experiment", exp_id, "EDIT")
        yield Team(server.url, pg, artifacts, admin, writer, reader, str(exp_id))
    finally:
        if server is not None:
            server.stop(signal.SIGKILL)  # at once: SIGTERM waits out the clients' keep-alive connections
        pg.stop()


@dataclass(frozen=True)
class Job:
    proc: subprocess.CompletedProcess
    work: Path
    seconds: float


def train(team: Team, work: Path, who: Account | None, uri: str | None = None) -> Job:
    """``uavexp-train`` on the team's server (or ``uri``) in ``work`` (its temporary files there too), logged in
    as ``who`` through MLflow's environment variables only."""
    (work / "tmp").mkdir(parents=True)
    e = env()
    for name in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD", "MLFLOW_TRACKING_URI"):
        e.pop(name, None)
    if who is not None:
        e |= {"MLFLOW_TRACKING_USERNAME": who.username, "MLFLOW_TRACKING_PASSWORD": who.password}
    e["TMPDIR"] = str(work / "tmp")
    args = [*JOB, f"tracking.uri={uri or team.url}"]
    t0 = time.time()
    proc = subprocess.run(
        [str(BIN / "uavexp-train"), *args], cwd=work, env=e, capture_output=True, text=True, timeout=600
    )
    return Job(proc, work, time.time() - t0)


def runs(team: Team) -> list:
    """Every run of the team's experiment, as the admin sees them."""
    search = {"experiment_ids": [team.experiment_id]}
    body = _ok(api(team.url, team.admin, "POST", "/api/2.0/mlflow/runs/search", search))
    return body.get("runs", [])


def _one_line_refusal(job: Job, starts: str) -> str:
    """The job failed with status 2 and one line (the last of stderr), before it trained: no checkpoint."""
    err = job.proc.stderr
    assert job.proc.returncode == 2, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"uavexp-train: error: {starts}"), err[-3000:]
    trained = [p for p in job.work.rglob("*") if p.suffix == ".zip" or p.name in ("checkpoints", "eval")]
    assert not trained, trained
    return last


@pytest.fixture(scope="module")
def writer_job(team: Team, tmp_path_factory: pytest.TempPathFactory) -> tuple[Job, str]:
    job = train(team, tmp_path_factory.mktemp("writer"), team.writer)
    assert job.proc.returncode == 0, job.proc.stderr[-3000:]
    found = re.search(r"MLflow run (\w+) in ", job.proc.stdout)
    assert found, job.proc.stdout[-2000:]
    return job, found.group(1)


def test_a_writers_job_lands_finished_in_postgresql_with_its_artifacts_in_the_served_folder(team, writer_job):
    from mlflow.tracking import MlflowClient

    _, run_id = writer_job
    with logged_in(team.writer):
        client = MlflowClient(team.url)
        run = client.get_run(run_id)
        arts = artifact_paths(client, run_id)
    assert run.info.status == "FINISHED" and run.info.experiment_id == team.experiment_id
    assert arts >= TRAIN_ARTIFACTS, sorted(TRAIN_ARTIFACTS - arts)
    assert run.data.params["tracking.uri"] == team.url  # the URI alone: the login stayed in the environment
    # the run is PostgreSQL's ...
    rows = team.pg.query("mlflow", "SELECT status, experiment_id, artifact_uri FROM runs WHERE run_uuid = %s", run_id)
    assert len(rows) == 1 and rows[0][0] == "FINISHED" and str(rows[0][1]) == team.experiment_id, rows
    assert rows[0][2].startswith("mlflow-artifacts:"), rows  # uploaded through the server
    # ... and its files are in the folder the server serves
    stored = team.artifacts / team.experiment_id / run_id / "artifacts"
    for path in ("config.yaml", "checkpoints/last.zip", "eval/episodes.csv"):
        assert (stored / path).is_file(), sorted(str(p.relative_to(team.artifacts)) for p in team.artifacts.rglob("*"))


def _contents(root: Path) -> Iterator[tuple[str, bytes]]:
    """Every file under ``root``, and every member of the zips among them (SB3's models, checkpoints)."""
    for path in sorted(root.rglob("*")):
        if not path.is_file() or path.is_symlink():
            continue
        yield str(path), path.read_bytes()
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as z:
                for name in z.namelist():
                    yield f"{path}!{name}", z.read(name)


def _leaks(texts: Iterator[tuple[str, bytes]], who: Account) -> tuple[list[str], int]:
    """The names of the texts holding ``who``'s password (or its Basic token), and how many were read."""
    found, n = [], 0
    for name, data in texts:
        n += 1
        found += [name for secret in who.secrets() if secret in data]
    return found, n


def test_no_password_in_anything_the_job_wrote_or_logged(team, writer_job, tmp_path):
    from mlflow.tracking import MlflowClient

    job, run_id = writer_job
    with logged_in(team.writer):
        client = MlflowClient(team.url)
        run = client.get_run(run_id)
        downloaded = Path(client.download_artifacts(run_id, "", str(tmp_path)))
    assert (downloaded / "config.yaml").is_file() and (downloaded / "model" / "model.zip").is_file()
    # its working folder (Hydra's output: .hydra/, the log; the tracking spool; checkpoints; eval), its temporary
    # files, what the server stored, what it printed, every param and tag
    out_dirs = list(job.work.glob("outputs/runs/*/*"))
    assert len(out_dirs) == 1 and (out_dirs[0] / ".hydra" / "config.yaml").is_file(), out_dirs
    record = json.dumps({"params": run.data.params, "tags": run.data.tags}).encode()
    texts = [
        *_contents(job.work),
        *_contents(team.artifacts),
        *_contents(downloaded),
        ("stdout", job.proc.stdout.encode()),
        ("stderr", job.proc.stderr.encode()),
        ("params and tags", record),
    ]
    leaks, n = _leaks(iter(texts), team.writer)
    assert not leaks, leaks
    assert n > 20, n  # the grep saw the job's files, not an empty folder
    assert team.url.encode() in (out_dirs[0] / ".hydra" / "config.yaml").read_bytes()  # the grep reads what's there


@pytest.mark.parametrize("login", ["wrong password", "none"])
def test_a_refused_login_fails_before_training_in_one_line_with_no_run(team, tmp_path, login):
    before = {r["info"]["run_id"] for r in runs(team)}
    who = Account(team.writer.username, secrets.token_urlsafe(18)) if login == "wrong password" else None
    job = train(team, tmp_path, who)
    last = _one_line_refusal(job, f"invalid credentials for tracking.uri='{team.url}'")
    if who is not None:
        assert "MLFLOW_TRACKING_USERNAME='writer'" in last, last
        assert not _leaks(iter([*_contents(tmp_path), ("stderr", job.proc.stderr.encode())]), who)[0]
    else:
        assert "set MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD" in last, last
    assert {r["info"]["run_id"] for r in runs(team)} == before  # no run created


def test_a_read_only_account_browses_but_its_job_fails_in_one_line_leaving_no_run(team, writer_job, tmp_path):
    from mlflow.tracking import MlflowClient

    _, run_id = writer_job
    with logged_in(team.reader):  # browse: the runs, one run's params and files
        client = MlflowClient(team.url)
        seen = {r.info.run_id for r in client.search_runs([team.experiment_id])}
        assert run_id in seen
        assert client.get_run(run_id).data.params["tracking.uri"] == team.url
        assert "config.yaml" in {f.path for f in client.list_artifacts(run_id)}
    before = runs(team)
    job = train(team, tmp_path, team.reader)
    last = _one_line_refusal(job, f"invalid tracking.uri='{team.url}': user 'reader'")
    assert f"lacks the permission to write runs to experiment '{EXPERIMENT}' (EDIT" in last, last
    after = runs(team)
    assert {r["info"]["run_id"] for r in after} == {r["info"]["run_id"] for r in before}  # no run made
    assert not team.pg.query("mlflow", "SELECT run_uuid FROM runs WHERE status = 'RUNNING'")
    assert not _leaks(iter([*_contents(tmp_path), ("stderr", job.proc.stderr.encode())]), team.reader)[0]


def test_a_uri_with_a_login_is_refused_before_anything_runs(team, tmp_path):
    host = team.url.removeprefix("http://")
    job = train(team, tmp_path, None, f"http://{team.writer.username}:{team.writer.password}@{host}")
    last = _one_line_refusal(job, f"invalid tracking.uri='http://writer:***@{host}'")
    assert "MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD" in last, last
    assert team.writer.password not in job.proc.stderr + job.proc.stdout
    assert not (tmp_path / "outputs").exists()  # refused before Hydra made the job's folder
