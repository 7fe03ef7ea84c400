"""The one place that talks to MLflow: the store, runs and their data, provenance, dead-run detection.

- :mod:`~uavexp.tracking.store`: the tracking URI (default: SQLite under ``outputs/``), checked before use;
  experiments.
- :mod:`~uavexp.tracking.runs`: the one "start a tagged run"; a job's run and the :class:`RunLogger` passed to
  what logs to it.
- :mod:`~uavexp.tracking.records`: reading runs and artifacts back.
- :mod:`~uavexp.tracking.provenance`: versions, machine, commit, host and pid of a run; config flattening.
- :mod:`~uavexp.tracking.dead`: runs left RUNNING by a dead process become FAILED.
- :mod:`~uavexp.tracking.spool`, :mod:`~uavexp.tracking.ops`, :mod:`~uavexp.tracking.outage`: a job's records
  (typed operations) kept on local disk while the store is away, and the outage said once.
- :mod:`~uavexp.tracking.sb3`: SB3's logger into a job's run.

Every other module records through these functions and never imports MLflow. MLflow itself is imported when a
store is opened or a run is logged to, so that checking a command line does not pay for it.

Example:
    >>> from uavexp import tracking
    >>> tracking.check_uri("sqlite:////tmp/mlflow.db")
    'sqlite:////tmp/mlflow.db'
"""

from typing import TYPE_CHECKING

from uavexp.tracking.dead import mark_dead_runs_failed
from uavexp.tracking.provenance import flatten, git_commit, machine, process_tags, provenance_tags, versions
from uavexp.tracking.records import RunRecord, download, evaluations_of, get_run, metric_history, search_runs
from uavexp.tracking.runs import (
    Run,
    RunLogger,
    fluent_run_id,
    open_run,
    resume_run,
    start_run,
    sync,
    wait_for_store,
)
from uavexp.tracking.spool import TrackingUnavailable, is_local
from uavexp.tracking.store import (
    NOTE_TAG,
    PARENT_ENV,
    check_uri,
    completion_metric,
    connect,
    dashboard_url,
    default_uri,
    experiment_id,
    project_root,
    resolve_uri,
    warm_up,
)

if TYPE_CHECKING:  # the store's client, for type hints elsewhere (MLflow is imported when a store is opened)
    from mlflow.tracking import MlflowClient as Client

__all__ = [
    "NOTE_TAG",
    "PARENT_ENV",
    "Client",
    "Run",
    "RunLogger",
    "RunRecord",
    "TrackingUnavailable",
    "check_uri",
    "completion_metric",
    "connect",
    "dashboard_url",
    "default_uri",
    "download",
    "evaluations_of",
    "experiment_id",
    "flatten",
    "fluent_run_id",
    "get_run",
    "git_commit",
    "is_local",
    "machine",
    "mark_dead_runs_failed",
    "metric_history",
    "open_run",
    "process_tags",
    "project_root",
    "provenance_tags",
    "resolve_uri",
    "resume_run",
    "search_runs",
    "start_run",
    "sync",
    "versions",
    "wait_for_store",
    "warm_up",
]
