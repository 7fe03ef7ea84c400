"""A job's records on their way to the store: sent at once, or kept on local disk while the tracking server is
away, and delivered in order when it answers again.

Every record a job's run gets (metrics, params, tags, files, the model, the final status) is an *operation*
(:class:`~uavexp.tracking.ops.Operation`: a dataclass per kind, :mod:`uavexp.tracking.ops`) submitted to the run's
:class:`Spool`. While the store answers, an operation is sent at once, as a plain MLflow call would be. When a
call fails because the store is unreachable (connection refused or reset, a timeout, a 502/503/504, a locked
SQLite file), the operation and every later one are kept, in order, in the spool's folder (``pending.jsonl``, the
files they log copied beside it), and the job goes on; each later submission retries the oldest one, with a
backoff from 1 to 30 s (every 2 s while the end of the run waits). When the store answers again, everything kept
is delivered, oldest first. The end of the run (:meth:`Spool.close`) waits for the last delivery.

The job never waits on the store while it works: however long the store is away, submitting keeps what it
cannot send and returns. Only the end of the run (:meth:`Spool.close`) waits for the delivery of everything
kept, up to ``limit_s`` (``tracking.outage_limit_s``, 5 minutes by default) from the moment it starts
waiting, then raises :class:`TrackingUnavailable`, naming the folder that holds what the store did not
receive; ``uavexp-sync FOLDER`` delivers it later (:func:`uavexp.tracking.runs.sync`).

A run can start while the store is away: its creation is an operation too (``create``), the first one kept.
Until it is delivered the spool's ``run_id`` is a local placeholder (``local-...``, :func:`local_id`); the
delivery creates the run (tagged ``uavexp.local_id`` with the placeholder, so that a creation that may have
arrived is found rather than made twice) and every later operation goes to the run's real id.

One warning when a store goes away and one when it answers again, per outage rather than per spool: the spools
of a process share what they know of each store, and spools in other processes (a sweep's jobs under joblib,
Ray or submitit) share it through a folder they are given (``notes``: the sweep's ``.tracking/``), so that
the jobs of a sweep that meet one outage say so once between them.

Nothing is sent twice: params, tags, files and the status are the same when sent again; metrics whose first
send may have reached the store (a timeout after the request went out) are sent again only where the run's
history lacks them, and a model only if the run has none of that name.

Example (a store that answers: each operation is delivered at once, nothing is kept):
    >>> import tempfile
    >>> from pathlib import Path
    >>> from uavexp.tracking.ops import metrics_op
    >>> from uavexp.tracking.store import connect
    >>> client = connect(f"sqlite:///{tempfile.mkdtemp()}/mlflow.db")
    >>> from uavexp.tracking.store import experiment_id
    >>> run_id = client.create_run(experiment_id(client, "spool-demo")).info.run_id
    >>> spool = Spool(client, run_id, Path(tempfile.mkdtemp()), limit_s=60)
    >>> spool.submit(metrics_op({"loss": 0.5}, step=3))
    >>> spool.pending, client.get_run(run_id).data.metrics["loss"]
    ([], 0.5)
"""

from __future__ import annotations

import json
import logging
import re
import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from uavexp.tracking.ops import ArtifactOp, BatchOp, CreateOp, ModelOp, Operation, TerminateOp, ViewOp
from uavexp.tracking.outage import known_away, outage_began, outage_ended, transient

if TYPE_CHECKING:
    from mlflow.tracking import MlflowClient

log = logging.getLogger(__name__)


class _OneLinePerOutage(logging.Filter):
    """Drops urllib3's warning per retry of a request (``Retrying (Retry(total=...)) after connection broken``):
    the spool says when the store goes away and when it answers again, once each."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Retrying (")


_QUIET = _OneLinePerOutage()
logging.getLogger("urllib3.connectionpool").addFilter(_QUIET)  # a set: adding it twice keeps one


#: How long the end of a run waits for an absent store before it gives up (``tracking.outage_limit_s``).
DEFAULT_LIMIT_S = 300.0
#: The spool's record of what the store has not received yet, one operation per line.
JOURNAL = "pending.jsonl"
#: The run the spool belongs to, and its store.
META = "spool.json"
_BACKOFF_S = (1.0, 30.0)
#: ... and while the end of a run waits for the store, with nothing else to do, at most this long between tries.
_WAITING_S = 2.0

#: ... of which these say that the request never left: it cannot have been received.
_NOT_SENT = re.compile(r"Connection refused|NewConnectionError|Failed to establish a new connection")


#: The tag of a run created from a spool, the placeholder id it had until then.
LOCAL_ID_TAG = "uavexp.local_id"
_LOCAL = "local-"


def local_id() -> str:
    """A placeholder run id, for a run whose creation waits in its spool for the store."""
    return _LOCAL + uuid.uuid4().hex


def is_local(run_id: str | None) -> bool:
    """Whether ``run_id`` is a placeholder (:func:`local_id`): the store has not created the run yet."""
    return bool(run_id) and str(run_id).startswith(_LOCAL)


class TrackingUnavailable(RuntimeError):
    """The store did not answer for longer than the limit; ``directory`` keeps what it did not receive."""

    def __init__(self, uri: str, seconds: float, directory: Path) -> None:
        self.uri, self.seconds, self.directory = uri, seconds, directory
        super().__init__(
            f"the tracking store {uri} did not answer for {seconds:.0f} s; what it did not receive is kept in "
            f"{directory}; deliver it when the store is back with: uavexp-sync {directory}"
        )


_H = TypeVar("_H")


@dataclass(frozen=True)
class Handlers:
    """How a spool delivers the operations that are not plain MLflow calls (:mod:`uavexp.tracking.runs` gives
    them): ``create`` returns the created run's id; a spool without one refuses such an operation."""

    create: Callable[[MlflowClient, str, CreateOp], str] | None = None
    view: Callable[[MlflowClient, str, ViewOp], None] | None = None
    model: Callable[[MlflowClient, str, ModelOp], None] | None = None


class Spool:
    """The operations of run ``run_id`` on their way to ``client``'s store, kept in ``directory`` while it is away.

    ``handlers`` deliver the operations of other modules (:class:`Handlers`: creating the run, its view, its
    model); ``notes`` is a folder shared with other processes' spools
    (one warning per outage between them); ``clock`` and ``sleep`` are the time source (tests pass their own).
    """

    def __init__(
        self,
        client: MlflowClient,
        run_id: str,
        directory: Path,
        limit_s: float = DEFAULT_LIMIT_S,
        handlers: Handlers | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        notes: Path | None = None,
    ) -> None:
        self.client, self.run_id, self.directory, self.limit_s = client, run_id, Path(directory), float(limit_s)
        self.handlers = handlers or Handlers()
        self.clock, self.sleep, self.notes = clock, sleep, notes
        self.pending: list[Operation] = read_journal(self.directory)
        if self.pending:  # the process that kept it may have ended right after delivering the first one
            self.pending[0].uncertain = True
        self.offline_since: float | None = clock() if self.pending else None
        self._next_try = 0.0
        self._backoff = _BACKOFF_S[0]
        self._files = 0

    # ------------------------------------------------------------------------------------------ submitting
    def submit(self, op: Operation) -> None:
        """Deliver ``op`` now, or keep it (after the ones kept before it) if the store is away."""
        if not self.pending:
            try:
                self._deliver(op)
                if known_away(self.client.tracking_uri, self.notes):  # another spool saw the store go away
                    self._answered()
                return
            except Exception as e:
                if not transient(e):
                    raise
                self._offline(e, op)
        self.pending.append(self._kept(op))
        self._write_journal()
        self.flush(wait=False)

    def flush(self, wait: bool = True) -> None:
        """Deliver what is kept, oldest first: until all is delivered (``wait``; TrackingUnavailable after
        ``limit_s`` seconds of waiting), or while the store answers (``wait=False``: one try per backoff
        interval, and never an error for an absent store)."""
        deadline = self.clock() + self.limit_s
        while self.pending:
            now = self.clock()
            if wait:  # the job waits for the store alone now: try it often, not on the training's backoff
                self._next_try = min(self._next_try, now + _WAITING_S)
            if now < self._next_try:
                if not wait:
                    return
                self._check_deadline(now, deadline)
                self.sleep(min(self._next_try - now, deadline - now, 5.0))  # deadline > now: checked above
                continue
            op = self.pending[0]
            try:
                self._deliver(op)
            except Exception as e:
                if not transient(e):
                    raise
                self._offline(e, op)
                if wait:
                    self._check_deadline(self.clock(), deadline)
                continue
            self.pending.pop(0)
            self._write_journal()
            if not self.pending:
                self._answered()
                self.offline_since, self._backoff, self._next_try = None, _BACKOFF_S[0], 0.0

    def keep(self) -> None:
        """Write what is kept to the folder now (the process is about to end without delivering it)."""
        self.pending = [self._kept(op) for op in self.pending]
        self._write_journal()

    def close(self) -> None:
        """Wait until everything kept is delivered (TrackingUnavailable after waiting ``limit_s``), then remove
        the folder's journal and files."""
        self.flush(wait=True)
        for path in (self.directory / JOURNAL, self.directory / META):
            path.unlink(missing_ok=True)
        shutil.rmtree(self.directory / "files", ignore_errors=True)

    # ------------------------------------------------------------------------------------------ internals
    def _answered(self) -> None:
        """The store answers again: say so, unless another spool (in this process or beside it) has."""
        away = outage_ended(self.client.tracking_uri, self.notes)
        if away is not None:
            uri = self.client.tracking_uri
            log.warning("the tracking store %s answers again after %.0f s: what was kept is delivered", uri, away)

    def _offline(self, error: BaseException, op: Operation) -> None:
        now = self.clock()
        if self.offline_since is None:
            self.offline_since = now
            if outage_began(self.client.tracking_uri, self.notes):  # not said yet by another spool
                reason = str(error).splitlines()[0][:200] if str(error) else type(error).__name__
                log.warning(
                    "the tracking store %s does not answer (%s); the run goes on, its records kept in %s until it does",
                    self.client.tracking_uri,
                    reason,
                    self.directory,
                )
        if not _NOT_SENT.search(str(error)):
            op.uncertain = True  # it may have arrived: check before sending it again
        self._next_try = now + self._backoff
        self._backoff = min(2 * self._backoff, _BACKOFF_S[1])

    def _check_deadline(self, now: float, deadline: float) -> None:
        if now >= deadline:
            self._write_journal()
            away = now - (self.offline_since if self.offline_since is not None else now)
            raise TrackingUnavailable(self.client.tracking_uri, away, self.directory)

    def _kept(self, op: Operation) -> Operation:
        """``op`` as it is kept: the files it logs copied into the spool (the job may change or remove them)."""
        if op.FILES and not op.kept:
            self._files += 1
            folder = self.directory / "files" / f"{len(self.pending):05d}-{self._files}"
            folder.mkdir(parents=True, exist_ok=True)
            copies = {}
            for name, path in op.files().items():
                src = Path(path)
                dst = folder / src.name
                shutil.copy2(src, dst)
                copies[name] = str(dst)
            op.carry(copies)
            op.kept = True
        return op

    def _write_journal(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        meta = {"run_id": self.run_id, "tracking_uri": self.client.tracking_uri}
        (self.directory / META).write_text(json.dumps(meta) + "\n")
        tmp = self.directory / (JOURNAL + ".tmp")
        tmp.write_text("".join(op.to_json() + "\n" for op in self.pending))
        tmp.replace(self.directory / JOURNAL)

    def _deliver(self, op: Operation) -> None:
        """Send ``op``, an interrupt held until it is sent (:func:`uavexp.runtime.signals_held`)."""
        from uavexp.runtime import signals_held

        with signals_held():
            self._send(op)

    def _send(self, op: Operation) -> None:
        if isinstance(op, CreateOp):  # the run itself: from now on, its id is the store's
            self.run_id = str(self._handler(self.handlers.create, op)(self.client, self.run_id, op))
        elif isinstance(op, ViewOp):
            self._handler(self.handlers.view, op)(self.client, self.run_id, op)
        elif isinstance(op, ModelOp):
            self._handler(self.handlers.model, op)(self.client, self.run_id, op)
        elif isinstance(op, BatchOp):
            self._deliver_batch(op)
        elif isinstance(op, ArtifactOp):
            self.client.log_artifact(self.run_id, op.path, op.artifact_path)
        elif isinstance(op, TerminateOp):
            self.client.set_terminated(self.run_id, op.status)
        else:
            raise ValueError(f"unknown tracking operation {op.KIND!r}")

    @staticmethod
    def _handler(handler: _H | None, op: Operation) -> _H:
        if handler is None:
            raise ValueError(f"this spool has no handler of {op.KIND!r} operations (pass Handlers)")
        return handler

    def _deliver_batch(self, op: BatchOp) -> None:
        from mlflow.entities import Metric, Param, RunTag

        metrics = op.metrics or []
        if op.uncertain and metrics:  # drop what the store received the first time
            have = {
                key: {(m.timestamp, m.step, m.value) for m in self.client.get_metric_history(self.run_id, key)}
                for key in {m[0] for m in metrics}
            }
            metrics = [m for m in metrics if (m[2], m[3], m[1]) not in have[m[0]]]
        self.client.log_batch(
            self.run_id,
            metrics=[Metric(k, v, ts, step) for k, v, ts, step in metrics],
            params=[Param(k, v) for k, v in op.params or []],
            tags=[RunTag(k, v) for k, v in op.tags or []],
        )


def read_journal(directory: Path) -> list[Operation]:
    """The operations kept in spool folder ``directory`` (none if it has no journal)."""
    path = Path(directory) / JOURNAL
    if not path.is_file():
        return []
    return [Operation.from_json(line) for line in path.read_text().splitlines() if line.strip()]


def read_meta(directory: Path) -> dict[str, str]:
    """The run id and tracking URI of spool folder ``directory``; ValueError if it is not one."""
    path = Path(directory) / META
    if not path.is_file():
        raise ValueError(f"invalid spool folder {str(directory)!r}: no {META} (not a run's kept records)")
    return dict(json.loads(path.read_text()))
