"""The one module that talks to MLflow: store, experiments, runs, params, metrics, artifacts.

The default store is ``sqlite:///<project root>/outputs/mlflow.db`` (an
absolute URI, whatever the working directory), with artifacts beside it in
``outputs/mlartifacts``. ``tracking.uri`` takes any MLflow URI, a tracking
server included.

Example:
    >>> flatten({"world": {"n_obstacles": 5}, "eval": {"obstacles": [0, 5]}})
    {'world.n_obstacles': '5', 'eval.obstacles': '[0, 5]'}
"""

from __future__ import annotations

import fcntl
import json
import os
import platform
import socket
import subprocess
import sys
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # mlflow is imported where it is used: checking a command line needs none of it (2 s)
    from mlflow.tracking import MlflowClient

#: Set in the environment of a multirun's jobs: the MLflow run id of the sweep's parent run.
PARENT_ENV = "UAVEXP_PARENT_RUN_ID"
PACKAGES = ("uavexp", "numpy", "gymnasium", "stable-baselines3", "torch", "hydra-core", "omegaconf", "mlflow")


def project_root() -> Path:
    """``$UAVEXP_ROOT``, else the source checkout holding the package, else the working directory."""
    env = os.environ.get("UAVEXP_ROOT")
    if env:
        return Path(env).resolve()
    checkout = Path(__file__).resolve().parent.parent
    if (checkout / "pyproject.toml").is_file() and (checkout / "uavexp").is_dir():
        return checkout
    return Path.cwd().resolve()


def default_uri() -> str:
    return f"sqlite:///{project_root() / 'outputs' / 'mlflow.db'}"


def resolve_uri(uri: str | None) -> str:
    return default_uri() if uri is None else uri


def _artifact_root(uri: str) -> str | None:
    """Artifacts beside a SQLite store; the server's own choice otherwise."""
    if uri.startswith("sqlite:///"):
        db = Path(uri[len("sqlite:///") :])
        return (db.parent / "mlartifacts").resolve().as_uri()
    return None


def _file_store_allowed() -> bool:
    try:
        from mlflow.environment_variables import MLFLOW_ALLOW_FILE_STORE
    except ImportError:  # an MLflow from before the file store's maintenance mode
        return True
    return bool(MLFLOW_ALLOW_FILE_STORE.get())


def check_uri(uri: str | None) -> str:
    """``uri`` resolved, if it names a store MLflow will open; checked without touching it.

    MLflow 3 refuses its file store (``file:`` URIs and bare paths) unless
    ``MLFLOW_ALLOW_FILE_STORE=true``: that is a ValueError naming
    ``tracking.uri`` and what would be valid, before anything runs.

    Example:
        >>> check_uri("sqlite:////tmp/mlflow.db")
        'sqlite:////tmp/mlflow.db'
    """
    uri = resolve_uri(uri)
    scheme = urllib.parse.urlparse(uri).scheme
    if uri.startswith("databricks"):  # "databricks", "databricks://profile", "databricks-uc": not a path
        return uri
    if (scheme in ("", "file") or len(scheme) == 1) and not _file_store_allowed():  # len 1: a Windows drive
        raise ValueError(
            f"invalid tracking.uri={uri!r}: MLflow's file store is in maintenance mode and refuses to open; "
            f"use a database, e.g. tracking.uri=sqlite:///{project_root() / 'outputs' / 'mlflow.db'}, "
            "or a server, e.g. tracking.uri=http://127.0.0.1:5000 (or set MLFLOW_ALLOW_FILE_STORE=true)"
        )
    return uri


def _check_sqlite_file(uri: str, db: Path) -> None:
    """``db`` is missing (MLflow creates it) or a SQLite database this process can read and write."""
    if not db.exists():
        return
    if not db.is_file():
        raise ValueError(f"invalid tracking.uri={uri!r}: {db} is not a file; give the path of a SQLite database file")
    try:
        with open(db, "r+b") as f:
            head = f.read(16)
    except OSError as e:
        raise ValueError(f"invalid tracking.uri={uri!r}: cannot open {db} for writing ({e.strerror})") from None
    if head and head != b"SQLite format 3\x00":
        raise ValueError(f"invalid tracking.uri={uri!r}: {db} is not a SQLite database")


def connect(uri: str | None, timeout_s: float = 10.0) -> MlflowClient:
    """Point MLflow at ``uri`` and check, in seconds, that the store is usable.

    Raises ValueError naming ``tracking.uri`` when MLflow refuses the store
    (see :func:`check_uri`), the directory of a SQLite store cannot be written,
    a server does not answer, or MLflow cannot open the store.
    """
    uri = check_uri(uri)
    if uri.startswith("sqlite:///"):
        db = Path(uri[len("sqlite:///") :])
        try:
            db.parent.mkdir(parents=True, exist_ok=True)
            probe = db.parent / f".write-probe-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            raise ValueError(f"invalid tracking.uri={uri!r}: cannot write {db.parent} ({e.strerror})") from None
        _check_sqlite_file(uri, db)  # else MLflow retries for minutes
    elif uri.startswith(("http://", "https://")):
        try:
            with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout_s) as response:
                response.read()
        except (urllib.error.URLError, OSError) as e:
            raise ValueError(f"invalid tracking.uri={uri!r}: no MLflow server answers ({e})") from None
    import mlflow
    from mlflow.tracking import MlflowClient

    try:
        if uri.startswith("sqlite:///"):
            # The first client creates the tables; parallel jobs must not migrate one new file at once.
            with _file_lock(Path(uri[len("sqlite:///") :]).with_suffix(".lock")):
                client = MlflowClient(uri)
        else:
            client = MlflowClient(uri)
    except Exception as e:  # MLflow's store errors, a missing database driver, ...
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(f"invalid tracking.uri={uri!r}: MLflow cannot open this store ({first})") from None
    mlflow.set_tracking_uri(uri)
    return client


@contextmanager
def _file_lock(path: Path) -> Iterator[None]:
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def process_tags() -> dict[str, str]:
    """Who runs this run: host and pid, so a later start can tell a dead run from a live one."""
    return {"uavexp.host": socket.gethostname(), "uavexp.pid": str(os.getpid())}


def mark_dead_runs_failed(client: MlflowClient, experiment_id: str) -> list[str]:
    """RUNNING runs of this host whose process is gone (a hard kill) become FAILED; returns their ids."""
    host = socket.gethostname()
    dead = []
    for run in client.search_runs([experiment_id], filter_string="attributes.status = 'RUNNING'", max_results=1000):
        tags = run.data.tags
        if tags.get("uavexp.host") != host or not tags.get("uavexp.pid", "").isdigit():
            continue
        pid = int(tags["uavexp.pid"])
        if pid == os.getpid() or _alive(pid):
            continue
        client.set_tag(run.info.run_id, "uavexp.failure", f"process {pid} on {host} ended without closing the run")
        client.set_terminated(run.info.run_id, "FAILED")
        dead.append(run.info.run_id)
    return dead


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A zombie (killed, not yet reaped) counts as gone.
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


def experiment_id(client: MlflowClient, name: str) -> str:
    """The id of experiment ``name``, created (with artifacts beside a SQLite store) if missing."""
    from mlflow.exceptions import MlflowException

    exp = client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    try:
        return client.create_experiment(name, artifact_location=_artifact_root(client.tracking_uri))
    except MlflowException:
        # Another job created it meanwhile.
        exp = client.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> ``{"group.key": "value"}`` with stable names, for MLflow params."""
    out: dict[str, str] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, f"{name}."))
        elif isinstance(value, (list, tuple, Mapping)):
            out[name] = json.dumps(value) if isinstance(value, Mapping) else str(list(value))
        else:
            out[name] = str(value)
    return out


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5, check=True
        )
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=5)
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict[str, str]:
    found = {"python": sys.version.split()[0]}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return found


def machine() -> str:
    """The CPU model and core count, e.g. ``AMD EPYC 7B13, 2 cores`` (for comparing timings)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def provenance_tags() -> dict[str, str]:
    tags = {f"version.{k}": v for k, v in versions().items()}
    tags["uavexp.machine"] = machine()
    commit = git_commit()
    if commit:
        tags["mlflow.source.git.commit"] = commit
    return tags
