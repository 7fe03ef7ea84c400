"""Runs: creating a tagged run, logging to it, ending it, reading runs and their artifacts back.

Every run the framework makes (a train or eval job, a sweep's parent, a tuning
study and its trials) starts in :func:`start_run`, so each carries the same
provenance (versions, machine, commit), process tags (for dead-run detection),
``uavexp.kind`` and ``uavexp.study``. A job's run is MLflow's *active* run
(``activate=True``), and the ``log_*`` functions here write to it; a parent
run is written through its id (:class:`Run`).

Example:
    >>> import tempfile
    >>> from uavexp.tracking.store import connect
    >>> store = connect(f"sqlite:///{tempfile.mkdtemp()}/mlflow.db")
    >>> run = start_run(store, "demo", "a-run", "eval", params={"seed": 0}, activate=True)
    >>> log_metrics({"eval/completion_rate": 0.9})
    >>> end_run("FINISHED") == run.run_id
    True
    >>> record = get_run(store, run.run_id)
    >>> record.status, record.params["seed"], record.tags["uavexp.kind"], record.metrics["eval/completion_rate"]
    ('FINISHED', '0', 'eval', 0.9)
"""

from __future__ import annotations

import logging
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavexp.tracking.dead import mark_dead_runs_failed
from uavexp.tracking.outage import known_away, outage_began, outage_ended
from uavexp.tracking.provenance import process_tags, provenance_tags
from uavexp.tracking.spool import (
    DEFAULT_LIMIT_S,
    LOCAL_ID_TAG,
    Spool,
    batch_op,
    local_id,
    metrics_op,
    read_meta,
)
from uavexp.tracking.store import NOTE_TAG, completion_metric, experiment_id, show_completion

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from mlflow.tracking import MlflowClient

log = logging.getLogger(__name__)

#: MLflow accepts at most this many params in one call.
_PARAMS_PER_CALL = 100


@dataclass(frozen=True)
class RunRecord:
    """A run as read back from the store: identity, status and its data."""

    run_id: str
    name: str
    status: str
    experiment_id: str
    tags: dict[str, str]
    params: dict[str, str]
    metrics: dict[str, float]
    #: When it started, in ms since the epoch (MLflow's ``start_time``).
    start_time: int = 0


@dataclass(frozen=True)
class Run:
    """A run addressed by id (not necessarily the active one): a sweep's parent, a study or a trial."""

    client: MlflowClient
    run_id: str

    def log_params(self, params: Mapping[str, Any]) -> None:
        for key, value in params.items():
            self.client.log_param(self.run_id, key, value)

    def log_metric(self, key: str, value: float, step: int | None = None) -> None:
        self.client.log_metric(self.run_id, key, value, step=step)

    def set_tag(self, key: str, value: str) -> None:
        self.client.set_tag(self.run_id, key, value)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def end(self, status: str) -> None:
        """End the run as ``FINISHED``, ``FAILED`` or ``KILLED``."""
        self.client.set_terminated(self.run_id, status)


def start_run(
    client: MlflowClient,
    experiment: str,
    name: str,
    kind: str,
    *,
    tags: Mapping[str, str] | None = None,
    params: Mapping[str, Any] | None = None,
    texts: Mapping[str, str] | None = None,
    parent: str | None = None,
    activate: bool = False,
    description: str | None = None,
    spool_dir: Path | None = None,
    outage_limit_s: float | None = None,
    notes: Path | None = None,
) -> Run:
    """Create a run in ``experiment`` (created if missing) with the framework's tags, params and text artifacts.

    Runs of this experiment left RUNNING by a dead process are marked FAILED first, each with a note on stderr.

    An active run (``activate``) starts whether or not the store answers: its creation is the first record of
    its spool, and until the store has it the run's id is a placeholder (:func:`~uavexp.tracking.spool.local_id`;
    :func:`end_run` gives the store's).

    :param kind: the ``uavexp.kind`` tag: ``train``, ``eval``, ``sweep``, ``tune``, ``trial``.
    :param tags: more tags (they win over the framework's).
    :param params: logged as MLflow params, values as strings.
    :param texts: artifact path -> text, e.g. ``{"config.yaml": ...}``.
    :param parent: the parent run's id (a sweep's jobs, a study's trials).
    :param activate: make it this process's active run, which the ``log_*`` functions write to, through a
        :class:`~uavexp.tracking.spool.Spool` in ``spool_dir`` (a temporary folder if None) that keeps what
        the store cannot receive; the end of the run waits for it up to ``outage_limit_s`` seconds (5 minutes if
        None).
    :param description: the experiment's description, when this run creates it.
    :param notes: a folder shared with other processes' runs (a sweep's), so that they warn once per outage.
    """
    all_tags = {**provenance_tags(), **process_tags(), "uavexp.kind": kind, "uavexp.study": experiment}
    if parent:
        all_tags["mlflow.parentRunId"] = parent
        all_tags["uavexp.sweep_parent"] = parent
    all_tags.update(tags or {})
    if activate:  # the creation, and what follows, go through the run's spool, as everything the job logs later
        spool = _activate(client, local_id(), spool_dir, outage_limit_s, notes)
        create = {"experiment": experiment, "description": description, "run_name": name, "tags": all_tags}
        try:
            spool.submit({"kind": "create", **create, "start_time": int(time.time() * 1000)})
        except BaseException:  # refused (not kept for later): no run, none active
            _Active.spool = None
            raise
        log_params(params or {})
        for path, text in (texts or {}).items():
            log_text(text, path)
        return Run(client, spool.run_id)
    exp_id = _experiment_of_new_run(client, experiment, description)
    run_id = client.create_run(exp_id, run_name=name, tags=all_tags).info.run_id
    run = Run(client, run_id)
    for chunk in _param_chunks(params or {}):
        client.log_batch(run_id, params=[_param(k, str(v)) for k, v in chunk.items()])
    for path, text in (texts or {}).items():
        client.log_text(run_id, text, path)
    return run


def _experiment_of_new_run(client: MlflowClient, experiment: str, description: str | None) -> str:
    """The id of ``experiment`` (created if missing), its runs left RUNNING by a dead process marked FAILED."""
    exp_id = experiment_id(client, experiment, description)
    for run_id in mark_dead_runs_failed(client, exp_id):
        print(
            f"note: run {run_id} was RUNNING but its process is gone; marked FAILED "
            f"(continue it with: uavexp-train resume={run_id})",
            file=sys.stderr,
        )
    return exp_id


class _Active:
    """This process's active run: its spool (every record goes through it)."""

    spool: Spool | None = None


def _activate(
    client: MlflowClient, run_id: str, spool_dir: Path | None, limit_s: float | None, notes: Path | None = None
) -> Spool:
    if _Active.spool is not None:
        raise RuntimeError(f"run {_Active.spool.run_id} is active in this process; end it first")
    directory = Path(spool_dir) if spool_dir is not None else Path(tempfile.mkdtemp(prefix="uavexp-spool-"))
    limit = DEFAULT_LIMIT_S if limit_s is None else limit_s
    _Active.spool = Spool(client, run_id, directory, limit, handlers=HANDLERS, notes=notes)
    return _Active.spool


def _spool() -> Spool:
    if _Active.spool is None:
        raise RuntimeError("no active run: start one with start_run(..., activate=True)")
    return _Active.spool


def _deliver_create(client: MlflowClient, placeholder: str, op: dict[str, Any]) -> str:
    """Create the run of a ``create`` operation (its placeholder id as the tag ``uavexp.local_id``); its id. A
    creation that may have arrived already is looked up by that tag rather than made twice."""
    exp_id = _experiment_of_new_run(client, op["experiment"], op.get("description"))
    if op.get("uncertain"):
        query = f"tags.`{LOCAL_ID_TAG}` = '{placeholder}'"
        found = client.search_runs([exp_id], filter_string=query, max_results=1)
        if found:
            return str(found[0].info.run_id)
    tags = {**op["tags"], LOCAL_ID_TAG: placeholder}
    run = client.create_run(exp_id, start_time=op.get("start_time"), tags=tags, run_name=op["run_name"])
    return str(run.info.run_id)


def _deliver_view(client: MlflowClient, run_id: str, op: dict[str, Any]) -> None:
    exp_id = op.get("experiment_id") or client.get_run(run_id).info.experiment_id
    show_completion(client, exp_id, tuple(op["counts"]))


def _deliver_model(client: MlflowClient, run_id: str, op: dict[str, Any]) -> None:
    from uavexp.tracking.models import deliver_model

    deliver_model(client, run_id, op)


#: How the spool delivers the operations of this package that are not plain MLflow calls.
HANDLERS = {"create": _deliver_create, "view": _deliver_view, "model": _deliver_model}


def _param(key: str, value: str) -> Any:
    from mlflow.entities import Param

    return Param(key, value)


def resume_run(
    client: MlflowClient,
    run_id: str,
    tags: Mapping[str, str],
    spool_dir: Path | None = None,
    outage_limit_s: float | None = None,
) -> Run:
    """Make an existing run the active one again (to continue it: RUNNING), with this process's tags and ``tags``."""
    client.update_run(run_id, status="RUNNING")
    client.log_batch(run_id, tags=[_tag(k, v) for k, v in {**process_tags(), **tags}.items()])
    _activate(client, run_id, spool_dir, outage_limit_s)
    return Run(client, run_id)


def _tag(key: str, value: str) -> Any:
    from mlflow.entities import RunTag

    return RunTag(key, value)


def active_run_id() -> str | None:
    """The id of this process's active run, else of MLflow's own active run if any (without importing MLflow
    when nothing did)."""
    if _Active.spool is not None:
        return _Active.spool.run_id
    mlflow = sys.modules.get("mlflow")
    active = getattr(mlflow, "active_run", None)
    run = active() if active is not None else None
    return None if run is None else str(run.info.run_id)


def end_run(status: str = "FINISHED") -> str | None:
    """End the active run, if there is one, with ``status``, once the store has received all of it; its id (the
    store's, for a run whose creation was kept in its spool).

    TrackingUnavailable if the store stays away past the limit: the run's records, its end included, stay in
    the spool's folder (``uavexp-sync`` delivers them), and the run is no longer active here.
    """
    spool = _Active.spool
    if spool is None:
        return None
    try:
        spool.submit({"kind": "terminate", "status": status})
        spool.close()
    finally:
        _Active.spool = None
    return spool.run_id


def abandon_run(status: str) -> str | None:
    """End the active run without waiting for the store (it is away): ``status`` is kept in the spool's folder
    after what it has not received, for ``uavexp-sync``; the run's id (a placeholder if the store has not
    created it yet)."""
    spool = _Active.spool
    if spool is None:
        return None
    _Active.spool = None
    spool.pending.append({"kind": "terminate", "status": status})
    spool.keep()
    return spool.run_id


def log_metrics(metrics: Mapping[str, float], step: int | None = None) -> None:
    """Log metrics to the active run."""
    _spool().submit(metrics_op(metrics, step))


def log_params(params: Mapping[str, Any]) -> None:
    """Log params to the active run."""
    for chunk in _param_chunks(params):
        _spool().submit(batch_op(params=chunk))


def _param_chunks(params: Mapping[str, Any]) -> list[dict[str, Any]]:
    """``params`` in pieces of at most the number MLflow takes in one call."""
    items = list(params.items())
    return [dict(items[i : i + _PARAMS_PER_CALL]) for i in range(0, len(items), _PARAMS_PER_CALL)]


def set_tags(tags: Mapping[str, str]) -> None:
    """Set tags of the active run."""
    _spool().submit(batch_op(tags=tags))


def log_completion(completion: dict[int, float]) -> None:
    """Log completion per obstacle count to the active run as the short metrics ``completion_N`` that its
    experiment's runs table shows, adding any new count to the table's view."""
    spool = _spool()
    spool.submit(metrics_op({completion_metric(n): rate for n, rate in completion.items()}))
    spool.submit({"kind": "view", "counts": sorted(completion)})  # the run's experiment, once it has one


def set_note(markdown: str) -> None:
    """The active run's description, shown on its page of the MLflow UI."""
    set_tags({NOTE_TAG: markdown})


def log_artifact(path: str | Path, artifact_path: str | None = None) -> None:
    """Log a local file to the active run, under ``artifact_path``."""
    _spool().submit({"kind": "artifact", "path": str(path), "artifact_path": artifact_path})


def log_text(text: str, artifact_file: str) -> None:
    """Log ``text`` to the active run as the file ``artifact_file`` (e.g. ``config.yaml``)."""
    _log_written("texts", artifact_file, lambda path: path.write_text(text))


def log_figure(figure: Figure, artifact_file: str) -> None:
    """Log a matplotlib figure to the active run as ``artifact_file`` (e.g. ``figures/x.png``)."""
    _log_written("figures", artifact_file, figure.savefig)


def _log_written(kind: str, artifact_file: str, write: Any) -> None:
    """Write a file with ``write(path)`` into the spool's folder and log it as ``artifact_file``."""
    spool = _spool()
    path = spool.directory / "files" / kind / artifact_file
    path.parent.mkdir(parents=True, exist_ok=True)
    write(path)
    folder = str(Path(artifact_file).parent)
    spool.submit({"kind": "artifact", "path": str(path), "artifact_path": None if folder == "." else folder})


def sync(directory: str | Path, uri: str | None = None, limit_s: float = 60.0) -> tuple[str, int]:
    """Deliver what spool folder ``directory`` kept (``uavexp-sync``) to its run's store, or to ``uri``; returns
    the run id (the store's, the run created first if the job could not create it) and the number of
    operations delivered. TrackingUnavailable if the store does not answer within ``limit_s``; ValueError if
    ``directory`` is no spool folder."""
    from uavexp.tracking.store import connect

    meta = read_meta(Path(directory))
    client = connect(uri or meta["tracking_uri"], wait_s=limit_s)
    spool = Spool(client, meta["run_id"], Path(directory), limit_s, handlers=HANDLERS)
    n = len(spool.pending)
    spool.close()
    return spool.run_id, n


def wait_for_store(uri: str | None, limit_s: float, notes: Path | None = None) -> MlflowClient:
    """The store at ``uri``, a server that does not answer waited for up to ``limit_s`` (a sweep's driver at its
    end): one warning when it does not answer and one when it answers again, unless a spool of this process or
    of those sharing the folder ``notes`` (the sweep's jobs) has said so. ValueError as
    :func:`~uavexp.tracking.store.connect`'s."""
    from uavexp.tracking.store import ServerAway, check_uri, connect

    uri = check_uri(uri)
    try:
        client = connect(uri)
    except ServerAway:
        if outage_began(uri, notes):
            log.warning("the tracking store %s does not answer; waiting up to %.0f s for it", uri, limit_s)
        client = connect(uri, wait_s=limit_s)
    if known_away(uri, notes) and (away := outage_ended(uri, notes)) is not None:
        log.warning("the tracking store %s answers again after %.0f s", uri, away)
    return client


def log_policy_model(model_zip: str | Path, observations: Any) -> None:
    """Log the SB3 zip ``model_zip`` to the active run as the pyfunc model ``policy``
    (:mod:`uavexp.tracking.models`), through the run's spool (kept on local disk while the store is away).

    :param observations: a small batch of observations: the input example, from which MLflow infers the
        signature by running the model once.
    """
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        example = Path(tmp) / "input_example.npy"
        np.save(example, np.asarray(observations, dtype=np.float32))
        # A kept operation holds copies of its files: these may go once it is submitted.
        op = {"kind": "model", "zip": str(model_zip), "observations": str(example), "files": ["zip", "observations"]}
        _spool().submit(op)


def get_run(client: MlflowClient, run_id: str) -> RunRecord:
    """Run ``run_id`` of the store; ValueError if there is none."""
    try:
        run = client.get_run(run_id)
    except Exception:  # MLflow's "run not found" and a malformed id alike
        raise ValueError(f"no run {run_id!r} in {client.tracking_uri}") from None
    return _record(run)


def _record(run: Any) -> RunRecord:
    return RunRecord(
        run_id=run.info.run_id,
        name=run.info.run_name or "",
        status=run.info.status,
        experiment_id=run.info.experiment_id,
        tags=dict(run.data.tags),
        params=dict(run.data.params),
        metrics=dict(run.data.metrics),
        start_time=int(run.info.start_time or 0),
    )


def search_runs(client: MlflowClient, experiment: str, filter_string: str = "") -> list[RunRecord]:
    """The runs of experiment ``experiment`` that match ``filter_string`` (MLflow's search syntax).

    ValueError naming the experiments there are when ``experiment`` does not exist.
    """
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        names = ", ".join(e.name for e in client.search_experiments()) or "none"
        raise ValueError(f"invalid experiment={experiment!r}: no such MLflow experiment (found: {names})")
    runs = client.search_runs([exp.experiment_id], filter_string=filter_string, max_results=10_000)
    return [_record(r) for r in runs]


def metric_history(client: MlflowClient, run_id: str, key: str) -> list[tuple[int, float]]:
    """Every logged value of metric ``key`` of run ``run_id`` as ``(step, value)``, by step."""
    return sorted((int(m.step), float(m.value)) for m in client.get_metric_history(run_id, key))


def download(client: MlflowClient, run_id: str, artifact_path: str, dst: str | Path) -> Path:
    """Download artifact ``artifact_path`` of run ``run_id`` into directory ``dst``; its local path.

    ValueError if the run or the artifact does not exist.
    """
    import mlflow

    try:
        local = mlflow.artifacts.download_artifacts(
            run_id=run_id, artifact_path=artifact_path, dst_path=str(dst), tracking_uri=client.tracking_uri
        )
    except Exception:  # MLflow raises several kinds for a missing run or file
        raise ValueError(f"run {run_id!r} in {client.tracking_uri} has no artifact {artifact_path!r}") from None
    return Path(local)
