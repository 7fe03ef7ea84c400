"""Runs read back from the store: a run's record (status, tags, params, metrics), the runs of an experiment, a
metric's history, an artifact.

Example:
    >>> import tempfile
    >>> from uavexp.tracking.store import connect, experiment_id
    >>> store = connect(f"sqlite:///{tempfile.mkdtemp()}/mlflow.db")
    >>> run_id = store.create_run(experiment_id(store, "demo"), run_name="r").info.run_id
    >>> store.log_metric(run_id, "loss", 0.5, step=2)
    >>> get_run(store, run_id).name, metric_history(store, run_id, "loss"), len(search_runs(store, "demo"))
    ('r', [(2, 0.5)], 1)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mlflow.tracking import MlflowClient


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


def evaluations_of(client: MlflowClient, run: RunRecord) -> list[RunRecord]:
    """The finished evaluation runs of ``run``'s model (``uavexp-eval run=ID ...``) in its experiment, such as a
    generalist's tests on each family (experiments/benchmark_retest.py)."""
    query = f"attributes.status = 'FINISHED' and tags.`uavexp.overrides` LIKE '%run={run.run_id}%'"
    found = client.search_runs([run.experiment_id], filter_string=query, max_results=10_000)
    return [_record(r) for r in found]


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
