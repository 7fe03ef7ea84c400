"""Runs: creating a tagged run, logging to it, ending it (reading runs back: :mod:`uavexp.tracking.records`).

Every run the framework makes (a train or eval job, a sweep's parent, a tuning
study and its trials) starts here, so each carries the same provenance
(versions, machine, commit), process tags (for dead-run detection),
``uavexp.kind`` and ``uavexp.study``. A job's run is opened with
:func:`open_run` (or continued with :func:`resume_run`): its :class:`RunLogger`
is what logs to it, passed to whatever logs (the trainer, its callbacks, the
evaluation protocol), through a :class:`~uavexp.tracking.spool.Spool` that
keeps what the store cannot receive. It belongs to the process that opened it:
a forked worker cannot write to it and a spawned one cannot receive it. A run
addressed by id (a sweep's parent, a study, a trial) is made by
:func:`start_run` (:class:`Run`).

Example:
    >>> import tempfile
    >>> from uavexp.tracking.records import get_run
    >>> from uavexp.tracking.store import connect
    >>> store = connect(f"sqlite:///{tempfile.mkdtemp()}/mlflow.db")
    >>> run = open_run(store, "demo", "a-run", "eval", params={"seed": 0})
    >>> run.log_metrics({"eval/completion_rate": 0.9})
    >>> run.end("FINISHED") == run.run_id
    True
    >>> record = get_run(store, run.run_id)
    >>> record.status, record.params["seed"], record.tags["uavexp.kind"], record.metrics["eval/completion_rate"]
    ('FINISHED', '0', 'eval', 0.9)
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavexp.tracking.dead import mark_dead_runs_failed
from uavexp.tracking.ops import ArtifactOp, CreateOp, ModelOp, TerminateOp, ViewOp, batch_op, metrics_op
from uavexp.tracking.outage import known_away, outage_began, outage_ended
from uavexp.tracking.provenance import process_tags, provenance_tags
from uavexp.tracking.spool import DEFAULT_LIMIT_S, LOCAL_ID_TAG, Handlers, Spool, local_id, read_meta
from uavexp.tracking.store import NOTE_TAG, completion_metric, experiment_id, show_completion

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from mlflow.tracking import MlflowClient

log = logging.getLogger(__name__)

#: MLflow accepts at most this many params in one call.
_PARAMS_PER_CALL = 100


@dataclass(frozen=True)
class Run:
    """A run addressed by id: a sweep's parent, a study or a trial (a job's run is a :class:`RunLogger`)."""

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
    description: str | None = None,
) -> Run:
    """Create a run in ``experiment`` (created if missing) with the framework's tags, params and text artifacts,
    written through its id (:class:`Run`: a sweep's parent, a study, a trial; a job's run is :func:`open_run`'s).

    Runs of this experiment left RUNNING by a dead process are marked FAILED first, each with a note on stderr.

    :param kind: the ``uavexp.kind`` tag: ``train``, ``eval``, ``sweep``, ``tune``, ``trial``.
    :param tags: more tags (they win over the framework's).
    :param params: logged as MLflow params, values as strings.
    :param texts: artifact path -> text, e.g. ``{"config.yaml": ...}``.
    :param parent: the parent run's id (a sweep's jobs, a study's trials).
    :param description: the experiment's description, when this run creates it.
    """
    all_tags = _run_tags(experiment, kind, tags, parent)
    exp_id = _experiment_of_new_run(client, experiment, description)
    run_id = client.create_run(exp_id, run_name=name, tags=all_tags).info.run_id
    run = Run(client, run_id)
    for chunk in _param_chunks(params or {}):
        client.log_batch(run_id, params=[_param(k, str(v)) for k, v in chunk.items()])
    for path, text in (texts or {}).items():
        client.log_text(run_id, text, path)
    return run


def _run_tags(experiment: str, kind: str, tags: Mapping[str, str] | None, parent: str | None) -> dict[str, str]:
    """The framework's tags of a new run, then ``tags``."""
    all_tags = {**provenance_tags(), **process_tags(), "uavexp.kind": kind, "uavexp.study": experiment}
    if parent:
        all_tags["mlflow.parentRunId"] = parent
        all_tags["uavexp.sweep_parent"] = parent
    all_tags.update(tags or {})
    return all_tags


def open_run(
    client: MlflowClient,
    experiment: str,
    name: str,
    kind: str,
    *,
    tags: Mapping[str, str] | None = None,
    params: Mapping[str, Any] | None = None,
    texts: Mapping[str, str] | None = None,
    parent: str | None = None,
    description: str | None = None,
    spool_dir: Path | None = None,
    outage_limit_s: float | None = None,
    notes: Path | None = None,
) -> RunLogger:
    """A job's run, as :func:`start_run` makes one (same tags, params and texts), and its :class:`RunLogger`.

    It starts whether or not the store answers: its creation is the first record of its spool (in ``spool_dir``,
    a temporary folder if None), and until the store has it the run's id is a placeholder
    (:func:`~uavexp.tracking.spool.local_id`; :meth:`RunLogger.end` gives the store's). A creation the store
    refuses (not kept for later) raises, and leaves no run. The end of the run waits for what the spool keeps up
    to ``outage_limit_s`` seconds (5 minutes if None); ``notes`` is a folder shared with other processes' runs
    (a sweep's), so that they warn once per outage.

    A failure while logging ``params`` or ``texts`` ends the run (KILLED for an interrupt, else FAILED) before it
    is raised; a caller that must end it itself (a job, with its own message) logs them on the logger instead.
    """
    all_tags = _run_tags(experiment, kind, tags, parent)
    run = RunLogger._open(client, local_id(), spool_dir, outage_limit_s, notes)
    create = CreateOp(experiment, name, all_tags, description=description, start_time=int(time.time() * 1000))
    run._spool.submit(create)  # refused (not kept for later): no run, nothing to end
    try:
        run.log_params(params or {})
        for path, text in (texts or {}).items():
            run.log_text(text, path)
    except BaseException as e:
        try:
            run.end("KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
        except Exception:  # its end is kept in the spool: the first error is the one to see
            log.debug("ending run %s after %r failed", run.run_id, e, exc_info=True)
        raise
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


class RunLogger:
    """A job's run, open in this process: what logs to it (SB3's ``Logger`` is to a model what this is to a run).

    It owns the run's :class:`~uavexp.tracking.spool.Spool`: every record goes through it, sent at once or kept
    while the store is away. It is passed explicitly to whatever logs (nothing in the package holds it globally),
    and it belongs to the process that opened it: a use from another process (a forked worker) raises
    RuntimeError, naming the run and the process that owns it, and pickling it (what a spawned worker would
    need) raises TypeError. Made by :func:`open_run` and :func:`resume_run`; ended by :meth:`end` (or
    :meth:`abandon`, the store away), after which it takes nothing more.

    Example:
        >>> import pickle, tempfile
        >>> from uavexp.tracking.store import connect
        >>> run = open_run(connect(f"sqlite:///{tempfile.mkdtemp()}/mlflow.db"), "demo", "logged", "eval")
        >>> run.set_tags({"team": "uav"})
        >>> run.log_completion({0: 1.0, 5: 0.75})
        >>> pickle.dumps(run)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        TypeError: run ... only: a RunLogger cannot be pickled (a spawned worker cannot log to it)
        >>> run.end("FINISHED") == run.run_id, run.ended
        (True, True)
    """

    def __init__(self, spool: Spool) -> None:
        self._spool = spool
        self._pid = os.getpid()
        self._ended = False

    @classmethod
    def _open(
        cls, client: MlflowClient, run_id: str, spool_dir: Path | None, limit_s: float | None, notes: Path | None
    ) -> RunLogger:
        directory = Path(spool_dir) if spool_dir is not None else Path(tempfile.mkdtemp(prefix="uavexp-spool-"))
        limit = DEFAULT_LIMIT_S if limit_s is None else limit_s
        return cls(Spool(client, run_id, directory, limit, handlers=HANDLERS, notes=notes))

    def __repr__(self) -> str:
        state = "ended" if self._ended else "open"
        return f"RunLogger(run {self._spool.run_id}, {state}, process {self._pid})"

    def __reduce_ex__(self, protocol: Any) -> Any:
        raise TypeError(
            f"run {self._spool.run_id} is logged to by process {self._pid} only: a RunLogger cannot be pickled "
            "(a spawned worker cannot log to it)"
        )

    def _live(self) -> Spool:
        """The run's spool, for this process only, while the run is open."""
        if os.getpid() != self._pid:
            raise RuntimeError(
                f"run {self._spool.run_id} belongs to process {self._pid}: process {os.getpid()} (a forked "
                "worker) cannot log to it; log from the process that opened it"
            )
        if self._ended:
            raise RuntimeError(f"run {self._spool.run_id} has ended: it takes no more records")
        return self._spool

    @property
    def run_id(self) -> str:
        """The run's id: the store's once it has created the run, until then a placeholder
        (:func:`~uavexp.tracking.spool.is_local`)."""
        if os.getpid() != self._pid:
            self._live()  # raises: another process's run
        return self._spool.run_id

    @property
    def ended(self) -> bool:
        """Whether :meth:`end` or :meth:`abandon` has been called (it takes nothing more)."""
        return self._ended

    @property
    def directory(self) -> Path:
        """The run's spool folder (what the store has not received waits there)."""
        return self._spool.directory

    # ------------------------------------------------------------------------------------------ ending
    def end(self, status: str = "FINISHED") -> str:
        """End the run with ``status`` once the store has received all of it; its id (the store's, for a run
        whose creation was kept in its spool).

        TrackingUnavailable if the store stays away past the limit: the run's records, its end included, stay in
        the spool's folder (``uavexp-sync`` delivers them), and the run is ended here all the same.
        """
        spool = self._live()
        try:
            spool.submit(TerminateOp(status))
            spool.close()
        finally:
            self._ended = True
        return spool.run_id

    def abandon(self, status: str) -> str:
        """End the run without waiting for the store (it is away): ``status`` is kept in the spool's folder
        after what it has not received, for ``uavexp-sync``; the run's id (a placeholder if the store has not
        created it yet)."""
        spool = self._live()
        self._ended = True
        spool.pending.append(TerminateOp(status))
        spool.keep()
        return spool.run_id

    # ------------------------------------------------------------------------------------------ logging
    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        """Log metrics at ``step``."""
        self._live().submit(metrics_op(metrics, step))

    def log_params(self, params: Mapping[str, Any]) -> None:
        """Log params (values as strings)."""
        spool = self._live()
        for chunk in _param_chunks(params):
            spool.submit(batch_op(params=chunk))

    def set_tags(self, tags: Mapping[str, str]) -> None:
        """Set tags."""
        self._live().submit(batch_op(tags=tags))

    def log_completion(self, completion: Mapping[int, float]) -> None:
        """Log completion per obstacle count as the short metrics ``completion_N`` that its experiment's runs
        table shows, adding any new count to the table's view."""
        spool = self._live()
        spool.submit(metrics_op({completion_metric(n): rate for n, rate in completion.items()}))
        spool.submit(ViewOp(sorted(completion)))  # the run's experiment, once it has one

    def set_note(self, markdown: str) -> None:
        """The run's description, shown on its page of the MLflow UI."""
        self.set_tags({NOTE_TAG: markdown})

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        """Log a local file under ``artifact_path``."""
        self._live().submit(ArtifactOp(str(path), artifact_path))

    def log_text(self, text: str, artifact_file: str) -> None:
        """Log ``text`` as the file ``artifact_file`` (e.g. ``config.yaml``)."""
        self._log_written("texts", artifact_file, lambda path: path.write_text(text))

    def log_figure(self, figure: Figure, artifact_file: str) -> None:
        """Log a matplotlib figure as ``artifact_file`` (e.g. ``figures/x.png``)."""
        self._log_written("figures", artifact_file, figure.savefig)

    def _log_written(self, kind: str, artifact_file: str, write: Callable[[Path], Any]) -> None:
        """Write a file with ``write(path)`` into the spool's folder and log it as ``artifact_file``."""
        spool = self._live()
        path = spool.directory / "files" / kind / artifact_file
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path)
        folder = str(Path(artifact_file).parent)
        spool.submit(ArtifactOp(str(path), None if folder == "." else folder))

    def log_policy_model(self, model_zip: str | Path, observations: Any) -> None:
        """Log the SB3 zip ``model_zip`` as the run's pyfunc model ``policy`` (:mod:`uavexp.tracking.models`),
        kept on local disk while the store is away.

        :param observations: a small batch of observations, whose width gives the model's signature
            (:func:`uavexp.tracking.models.signature_of`).
        """
        import numpy as np

        spool = self._live()
        with tempfile.TemporaryDirectory() as tmp:
            example = Path(tmp) / "input_example.npy"
            np.save(example, np.asarray(observations, dtype=np.float32))
            # A kept operation holds copies of its files: these may go once it is submitted.
            spool.submit(ModelOp(str(model_zip), str(example)))


def _deliver_create(client: MlflowClient, placeholder: str, op: CreateOp) -> str:
    """Create the run of a ``create`` operation (its placeholder id as the tag ``uavexp.local_id``); its id. A
    creation that may have arrived already is looked up by that tag rather than made twice."""
    exp_id = _experiment_of_new_run(client, op.experiment, op.description)
    if op.uncertain:
        query = f"tags.`{LOCAL_ID_TAG}` = '{placeholder}'"
        found = client.search_runs([exp_id], filter_string=query, max_results=1)
        if found:
            return str(found[0].info.run_id)
    tags = {**op.tags, LOCAL_ID_TAG: placeholder}
    run = client.create_run(exp_id, start_time=op.start_time, tags=tags, run_name=op.run_name)
    return str(run.info.run_id)


def _deliver_view(client: MlflowClient, run_id: str, op: ViewOp) -> None:
    exp_id = op.experiment_id or client.get_run(run_id).info.experiment_id
    show_completion(client, exp_id, tuple(op.counts))


def _deliver_model(client: MlflowClient, run_id: str, op: ModelOp) -> None:
    from uavexp.tracking.models import deliver_model

    deliver_model(client, run_id, op)


#: How the spool delivers the operations of this package that are not plain MLflow calls.
HANDLERS = Handlers(create=_deliver_create, view=_deliver_view, model=_deliver_model)


def _param(key: str, value: str) -> Any:
    from mlflow.entities import Param

    return Param(key, value)


def resume_run(
    client: MlflowClient,
    run_id: str,
    tags: Mapping[str, str],
    spool_dir: Path | None = None,
    outage_limit_s: float | None = None,
) -> RunLogger:
    """Open an existing run again (to continue it: RUNNING), with this process's tags and ``tags``; its logger."""
    client.update_run(run_id, status="RUNNING")
    client.log_batch(run_id, tags=[_tag(k, v) for k, v in {**process_tags(), **tags}.items()])
    return RunLogger._open(client, run_id, spool_dir, outage_limit_s, None)


def _tag(key: str, value: str) -> Any:
    from mlflow.entities import RunTag

    return RunTag(key, value)


def fluent_run_id() -> str | None:
    """The id of MLflow's own active run (``mlflow.start_run()``, a user's) if any, without importing MLflow when
    nothing did. The package's runs are never MLflow's active run: each job's is its :class:`RunLogger`."""
    mlflow = sys.modules.get("mlflow")
    active = getattr(mlflow, "active_run", None)
    run = active() if active is not None else None
    return None if run is None else str(run.info.run_id)


def _param_chunks(params: Mapping[str, Any]) -> list[dict[str, Any]]:
    """``params`` in pieces of at most the number MLflow takes in one call."""
    items = list(params.items())
    return [dict(items[i : i + _PARAMS_PER_CALL]) for i in range(0, len(items), _PARAMS_PER_CALL)]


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
