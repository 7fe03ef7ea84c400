"""The store: which MLflow tracking URI, checked before use, and its experiments.

The default store is ``sqlite:///<project root>/outputs/mlflow.db`` (an
absolute URI, whatever the working directory), with artifacts beside it in
``outputs/mlartifacts``. ``tracking.uri`` takes any MLflow URI, a tracking
server included.

A tracking server that asks for a login (MLflow's ``basic-auth`` app, ``tracking=team``) gets it from MLflow's
own environment variables, ``MLFLOW_TRACKING_USERNAME`` and ``MLFLOW_TRACKING_PASSWORD``, never from the URI:
the URI is recorded with every run (its config, ``spool.json``), so :func:`check_uri` refuses one that holds a
password. :func:`connect` checks the login with one call before a job starts, and :func:`permitted` turns the
server's refusal of a write (HTTP 403) into one line naming the permission missing.

Example:
    >>> check_uri("sqlite:////tmp/mlflow.db")
    'sqlite:////tmp/mlflow.db'
"""

from __future__ import annotations

import fcntl
import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # mlflow is imported where it is used: checking a command line needs none of it (2 s)
    from mlflow.tracking import MlflowClient

#: Set in the environment of a multirun's jobs: the MLflow run id of the sweep's parent run.
PARENT_ENV = "UAVEXP_PARENT_RUN_ID"


def project_root() -> Path:
    """``$UAVEXP_ROOT``, else the source checkout holding the package, else the working directory."""
    env = os.environ.get("UAVEXP_ROOT")
    if env:
        return Path(env).resolve()
    checkout = Path(__file__).resolve().parents[2]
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

    """
    uri = resolve_uri(uri)
    _check_no_password(uri)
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


#: MLflow's environment variables of a tracking server's login (MLflow reads them on each request).
USERNAME_ENV, PASSWORD_ENV = "MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"


def _check_no_password(uri: str) -> None:
    """ValueError, the password masked, if ``uri`` holds a login: a server's (``http://user:pass@host``, a user
    alone too: MLflow would send it with an empty password) or a database's password.

    Example:
        >>> _check_no_password("http://alice:s3cret@127.0.0.1:5000")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: invalid tracking.uri='http://alice:***@127.0.0.1:5000': ... MLFLOW_TRACKING_USERNAME and ...
        >>> _check_no_password("http://127.0.0.1:5000")
    """
    try:
        parts = urllib.parse.urlsplit(uri)
        user, password = parts.username, parts.password
    except ValueError:  # a malformed netloc (e.g. a bad port): MLflow says what is wrong with it
        return
    http = parts.scheme in ("http", "https")
    if password is None and not (http and user is not None):
        return
    host = parts.netloc.rpartition("@")[2]
    login = f"{user}:***@" if password is not None else f"{user}@"
    masked = urllib.parse.urlunsplit(parts._replace(netloc=login + host))
    bare = urllib.parse.urlunsplit(parts._replace(netloc=(f"{user}@" if not http else "") + host))
    where = (
        f"MLflow's environment variables {USERNAME_ENV} and {PASSWORD_ENV}"
        if http
        else "the database client's own places (for PostgreSQL: PGPASSWORD or ~/.pgpass)"
    )
    raise ValueError(
        f"invalid tracking.uri={masked!r}: a URI with a login is recorded with every run (its config and params); "
        f"give the login in {where} instead, and tracking.uri={bare}"
    )


def refused(error: BaseException, uri: str, doing: str) -> ValueError | None:
    """The one-line ValueError for the server's refusal, in ``error`` (an MLflow call's), of this process's login
    (HTTP 401: ``MLFLOW_TRACKING_USERNAME`` and ``MLFLOW_TRACKING_PASSWORD`` wrong or missing) or of ``doing``
    (403: the account lacks the permission); None for any other error.

    Example:
        >>> from mlflow.exceptions import MlflowException
        >>> from mlflow.protos.databricks_pb2 import PERMISSION_DENIED
        >>> denied = MlflowException("Permission denied", error_code=PERMISSION_DENIED)
        >>> print(refused(denied, "http://127.0.0.1:5000", "write runs (EDIT)"))  # doctest: +ELLIPSIS
        invalid tracking.uri='http://127.0.0.1:5000': ... lacks the permission to write runs (EDIT): ...
        >>> refused(MlflowException("no such run"), "http://127.0.0.1:5000", "write runs (EDIT)") is None
        True
    """
    status = getattr(error, "get_http_status_code", None)
    code = status() if callable(status) else None
    user = os.environ.get(USERNAME_ENV)
    if code == 401:
        if user:
            return ValueError(
                f"invalid credentials for tracking.uri={uri!r} ({USERNAME_ENV}={user!r}): the server refused this "
                f"login; check {USERNAME_ENV} and {PASSWORD_ENV}"
            )
        return ValueError(
            f"invalid credentials for tracking.uri={uri!r}: the server asks for a login; set {USERNAME_ENV} and "
            f"{PASSWORD_ENV} (MLflow's environment variables)"
        )
    if code == 403:
        who = f"user {user!r} ({USERNAME_ENV})" if user else f"this login ({USERNAME_ENV} is not set)"
        return ValueError(
            f"invalid tracking.uri={uri!r}: {who} lacks the permission to {doing}: the server answered 403 "
            "Permission denied; ask its admin to grant it, or use an account that has it"
        )
    return None


@contextmanager
def permitted(client: MlflowClient, doing: str) -> Iterator[None]:
    """MLflow calls to ``client``'s store that need a permission, ``doing`` (e.g. ``"write runs to experiment
    'uavexp' (EDIT)"``): the server's refusal (HTTP 401 or 403) is a ValueError in one line (:func:`refused`)."""
    try:
        yield
    except Exception as e:
        error = refused(e, client.tracking_uri, doing)
        if error is None:
            raise
        raise error from None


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


def warm_up(uri: str | None) -> None:
    """Import what :func:`connect` to ``uri`` needs (MLflow and its store's module, most of its time) without
    touching the store: a caller can do it while another process checks its input, and connect only then.

    Example:
        >>> warm_up("sqlite:////tmp/never-created.db")
        >>> import os; os.path.exists("/tmp/never-created.db")
        False
    """
    import mlflow

    if check_uri(uri).startswith(("http://", "https://")):
        import mlflow.store.tracking.rest_store
    else:
        import mlflow.store.tracking.sqlalchemy_store  # noqa: F401


#: MLflow's own HTTP retries, kept short: a job's records wait out an outage in its spool
#: (:mod:`uavexp.tracking.spool`), not in a call that backs off for minutes (MLflow's default: 7 retries).
HTTP_RETRIES = {
    "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2",
    "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
    "MLFLOW_HTTP_REQUEST_TIMEOUT": "30",
}


class ServerAway(ValueError):
    """A tracking server that does not answer its health check (:func:`connect`): the line names ``tracking.uri``."""


def _wait_healthy(uri: str, timeout_s: float, wait_s: float) -> None:
    """Until the server at ``uri`` answers its health check (:class:`ServerAway` after ``wait_s`` seconds; at
    once if 0)."""
    deadline, pause = time.monotonic() + wait_s, 1.0
    while True:
        try:
            with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout_s) as response:
                response.read()
            return
        except (urllib.error.URLError, OSError) as e:
            if time.monotonic() + pause > deadline:
                waited = f" for {wait_s:.0f} s" if wait_s else ""
                raise ServerAway(f"invalid tracking.uri={uri!r}: no MLflow server answers{waited} ({e})") from None
        time.sleep(pause)
        pause = min(2 * pause, 30.0)


def connect(uri: str | None, timeout_s: float = 10.0, wait_s: float = 0.0, away_ok: bool = False) -> MlflowClient:
    """Point MLflow at ``uri`` and check, in seconds, that the store is usable.

    Raises ValueError naming ``tracking.uri`` when MLflow refuses the store
    (see :func:`check_uri`), the directory of a SQLite store cannot be written,
    a server does not answer (within ``wait_s`` seconds: a sweep's job waits out an
    outage; a single command fails at once), a server refuses this process's login
    (``MLFLOW_TRACKING_USERNAME`` and ``MLFLOW_TRACKING_PASSWORD``: one call checks it,
    a search of one experiment, which every server answers and every account may make),
    or MLflow cannot open the store.

    With ``away_ok``, a server that does not answer gets a client all the same (one that touches nothing: the
    first call is the caller's), for a caller that knows it answered before (a sweep's job: its driver opened
    the sweep's parent run there) and keeps its records in a spool meanwhile.
    """
    uri = check_uri(uri)
    answered = True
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
            _wait_healthy(uri, timeout_s, wait_s)
        except ServerAway:
            if not away_ok:
                raise
            answered = False
        for key, value in HTTP_RETRIES.items():
            os.environ.setdefault(key, value)
    # Downloads print no progress bars into the logs of jobs (a run's artifacts are small).
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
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
        raise _cannot_open(uri, e) from None
    if answered and uri.startswith(("http://", "https://")):
        _check_login(client)
    mlflow.set_tracking_uri(uri)
    return client


def _check_login(client: MlflowClient) -> None:
    """A server's refusal of this process's login as a ValueError now, before a job does anything: one call
    that every server answers and every account may make, a search of one experiment (with no login asked, the
    one round trip this costs). A server that does not answer it is left to the caller (a sweep's job starts in
    an outage; its spool waits for the server)."""
    from uavexp.tracking.outage import transient

    try:
        client.search_experiments(max_results=1)
    except Exception as e:
        error = refused(e, client.tracking_uri, "read experiments")
        if error is not None:
            raise error from None
        if transient(e):
            return
        raise _cannot_open(client.tracking_uri, e) from None


def _cannot_open(uri: str, error: BaseException) -> ValueError:
    """The one line for MLflow's ``error`` on opening the store at ``uri``: its first line."""
    first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return ValueError(f"invalid tracking.uri={uri!r}: MLflow cannot open this store ({first})")


@contextmanager
def _file_lock(path: Path) -> Iterator[None]:
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def experiment_id(client: MlflowClient, name: str, description: str | None = None) -> str:
    """The id of experiment ``name``, created (with artifacts beside a SQLite store) if missing.

    A new experiment, or one that MLflow's UI would not open on its runs table, is set up for the UI
    (:func:`setup_dashboard`) with ``description``. On a tracking server, the account's permission to write
    runs to it is checked: a refusal (a read-only account) is a ValueError in one line (:func:`permitted`).
    """
    with permitted(client, f"write runs to experiment {name!r} (EDIT permission on it)"):
        return _experiment_id(client, name, description)


def _experiment_id(client: MlflowClient, name: str, description: str | None) -> str:
    from mlflow.exceptions import MlflowException

    exp = client.get_experiment_by_name(name)
    if exp is not None:
        if KIND_TAG not in exp.tags:  # made before the dashboard was, or by another tool
            setup_dashboard(client, str(exp.experiment_id), name, description)
        elif client.tracking_uri.startswith(("http://", "https://")):
            # A server's permission for the run to come (EDIT on the experiment: MLflow's basic-auth app lets
            # every account read, and any account create an experiment of its own), checked before the run
            # exists: the same write, the same value. A read-only account is refused here, with no run made.
            client.set_experiment_tag(str(exp.experiment_id), KIND_TAG, exp.tags[KIND_TAG])
        return str(exp.experiment_id)
    try:
        exp_id = str(client.create_experiment(name, artifact_location=_artifact_root(client.tracking_uri)))
    except MlflowException as e:
        if refused(e, client.tracking_uri, "") is not None:
            raise
        # Another job created it meanwhile.
        exp = client.get_experiment_by_name(name)
        if exp is None:
            raise
        return str(exp.experiment_id)
    setup_dashboard(client, exp_id, name, description)
    return exp_id


# --------------------------------------------------------------------------------------- the MLflow UI
#: The experiment tag by which MLflow's UI opens an experiment as model training (its runs table), not GenAI.
KIND_TAG = "mlflow.experimentKind"
KIND = "custom_model_development"
#: The runs table's view that the dashboard URL opens (``viewStateShareKey``): completion per obstacle count.
VIEW_KEY = "uavexp"
VIEW_TAG = f"mlflow.sharedViewState.{VIEW_KEY}"
#: The experiment's description in the UI (markdown).
NOTE_TAG = "mlflow.note.content"
#: The obstacle counts whose completion the view shows, until a run logs others.
VIEW_OBSTACLES = (0, 5, 10)


def completion_metric(n_obstacles: int) -> str:
    """The short metric of completion at ``n_obstacles`` obstacles that the runs table shows, e.g. ``completion_5``."""
    return f"completion_{n_obstacles}"


def describe(name: str, description: str | None) -> str:
    """The experiment's description: ``description`` (or a default) and how to read its runs."""
    first = description or f"Runs of the uavexp study `{name}`."
    return (
        f"{first}\n\n"
        "One run per job: `train` runs (a model trained and evaluated), `eval` runs (a model or baseline "
        "evaluated), and a `sweep` run per `-m` sweep whose description compares its jobs. The columns "
        "`completion_N` are the completion rate on the test worlds with N obstacles; a run's page has the "
        "breakdown with Wilson 95% intervals, its artifacts the episode records, figures and replays."
    )


def setup_dashboard(
    client: MlflowClient,
    exp_id: str,
    name: str,
    description: str | None = None,
    obstacles: tuple[int, ...] = VIEW_OBSTACLES,
) -> None:
    """Tag experiment ``exp_id`` so that the MLflow UI opens it on its runs table (the model-training view) with
    the completion columns of ``obstacles`` (see :func:`dashboard_url`), and describe it."""
    client.set_experiment_tag(exp_id, KIND_TAG, KIND)
    client.set_experiment_tag(exp_id, VIEW_TAG, json.dumps(_view([], obstacles)))
    client.set_experiment_tag(exp_id, NOTE_TAG, describe(name, description))


def show_completion(client: MlflowClient, exp_id: str, obstacles: tuple[int, ...]) -> None:
    """Add the completion columns of ``obstacles`` to the runs table's view of experiment ``exp_id``."""
    exp = client.get_experiment(exp_id)
    try:
        columns = list(json.loads(exp.tags.get(VIEW_TAG, "{}")).get("selectedColumns", []))
    except (ValueError, AttributeError):  # a view edited by hand into something else: start again
        columns = []
    wanted = [f"metrics.`{completion_metric(n)}`" for n in obstacles]
    if not set(wanted) <= set(columns):
        shown = {c for c in columns if c.startswith(_COMPLETION)} | set(wanted)
        counts = tuple(int(c[len(_COMPLETION) : -1]) for c in shown)
        others = [c for c in columns if not c.startswith(_COMPLETION)]
        client.set_experiment_tag(exp_id, VIEW_TAG, json.dumps(_view(others, counts)))


_COMPLETION = "metrics.`completion_"


def _view(others: list[str], obstacles: tuple[int, ...]) -> dict[str, list[str]]:
    """The runs table's view: the columns ``others``, then completion per obstacle count in numeric order
    (``columnOrder`` too: the table orders metric columns by name otherwise, completion_10 before completion_5).

    >>> _view([], (10, 0, 5))["columnOrder"]
    ['metrics.`completion_0`', 'metrics.`completion_5`', 'metrics.`completion_10`']
    """
    columns = [*others, *(f"metrics.`{completion_metric(n)}`" for n in sorted(set(obstacles)))]
    return {"selectedColumns": columns, "columnOrder": columns}


def dashboard_url(server: str, exp_id: str) -> str:
    """The page of experiment ``exp_id`` on the MLflow UI at ``server``: its runs table with completion per
    obstacle count.

    Example:
        >>> dashboard_url("http://127.0.0.1:5000", "1")
        'http://127.0.0.1:5000/#/experiments/1/runs?workflowType=machine_learning&viewStateShareKey=uavexp'
    """
    query = f"workflowType=machine_learning&viewStateShareKey={VIEW_KEY}"
    return f"{server.rstrip('/')}/#/experiments/{exp_id}/runs?{query}"
