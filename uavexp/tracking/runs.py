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

import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uavexp.tracking.dead import mark_dead_runs_failed
from uavexp.tracking.provenance import process_tags, provenance_tags
from uavexp.tracking.store import NOTE_TAG, completion_metric, experiment_id, show_completion

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from mlflow.tracking import MlflowClient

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
) -> Run:
    """Create a run in ``experiment`` (created if missing) with the framework's tags, params and text artifacts.

    Runs of this experiment left RUNNING by a dead process are marked FAILED first, each with a note on stderr.

    :param kind: the ``uavexp.kind`` tag: ``train``, ``eval``, ``sweep``, ``tune``, ``trial``.
    :param tags: more tags (they win over the framework's).
    :param params: logged as MLflow params, values as strings.
    :param texts: artifact path -> text, e.g. ``{"config.yaml": ...}``.
    :param parent: the parent run's id (a sweep's jobs, a study's trials).
    :param activate: make it MLflow's active run, which the ``log_*`` functions write to.
    :param description: the experiment's description, when this run creates it.
    """
    exp_id = experiment_id(client, experiment, description)
    for run_id in mark_dead_runs_failed(client, exp_id):
        print(
            f"note: run {run_id} was RUNNING but its process is gone; marked FAILED "
            f"(continue it with: uavexp-train resume={run_id})",
            file=sys.stderr,
        )
    all_tags = {**provenance_tags(), **process_tags(), "uavexp.kind": kind, "uavexp.study": experiment}
    if parent:
        all_tags["mlflow.parentRunId"] = parent
        all_tags["uavexp.sweep_parent"] = parent
    all_tags.update(tags or {})
    if activate:
        import mlflow

        run_id = mlflow.start_run(experiment_id=exp_id, run_name=name, tags=all_tags).info.run_id
    else:
        run_id = client.create_run(exp_id, run_name=name, tags=all_tags).info.run_id
    run = Run(client, run_id)
    items = [(k, str(v)) for k, v in (params or {}).items()]
    for i in range(0, len(items), _PARAMS_PER_CALL):
        client.log_batch(run_id, params=[_param(k, v) for k, v in items[i : i + _PARAMS_PER_CALL]])
    for path, text in (texts or {}).items():
        client.log_text(run_id, text, path)
    return run


def _param(key: str, value: str) -> Any:
    from mlflow.entities import Param

    return Param(key, value)


def resume_run(client: MlflowClient, run_id: str, tags: Mapping[str, str]) -> Run:
    """Make an existing run the active one again (to continue it), with this process's tags and ``tags``."""
    import mlflow

    mlflow.start_run(run_id=run_id)
    mlflow.set_tags({**process_tags(), **tags})
    return Run(client, run_id)


def active_run_id() -> str | None:
    """The id of MLflow's active run in this process, if any (without importing MLflow when nothing did)."""
    mlflow = sys.modules.get("mlflow")
    active = getattr(mlflow, "active_run", None)
    run = active() if active is not None else None
    return None if run is None else str(run.info.run_id)


def end_run(status: str = "FINISHED") -> str | None:
    """End the active run, if there is one, with ``status``; its id."""
    run_id = active_run_id()
    if run_id is not None:
        sys.modules["mlflow"].end_run(status)
    return run_id


def log_metrics(metrics: Mapping[str, float], step: int | None = None) -> None:
    """Log metrics to the active run."""
    import mlflow

    mlflow.log_metrics(dict(metrics), step=step)


def log_params(params: Mapping[str, Any]) -> None:
    """Log params to the active run."""
    import mlflow

    mlflow.log_params(dict(params))


def set_tags(tags: Mapping[str, str]) -> None:
    """Set tags of the active run."""
    import mlflow

    mlflow.set_tags(dict(tags))


def log_completion(completion: dict[int, float]) -> None:
    """Log completion per obstacle count to the active run as the short metrics ``completion_N`` that its
    experiment's runs table shows, adding any new count to the table's view."""
    import mlflow

    run = mlflow.active_run()
    assert run is not None, "log_completion needs an active run"
    mlflow.log_metrics({completion_metric(n): rate for n, rate in completion.items()})
    show_completion(mlflow.MlflowClient(), run.info.experiment_id, tuple(sorted(completion)))


def set_note(markdown: str) -> None:
    """The active run's description, shown on its page of the MLflow UI."""
    set_tags({NOTE_TAG: markdown})


def log_artifact(path: str | Path, artifact_path: str | None = None) -> None:
    """Log a local file to the active run, under ``artifact_path``."""
    import mlflow

    mlflow.log_artifact(str(path), artifact_path=artifact_path)


def log_figure(figure: Figure, artifact_file: str) -> None:
    """Log a matplotlib figure to the active run as ``artifact_file`` (e.g. ``figures/x.png``)."""
    import mlflow

    mlflow.log_figure(figure, artifact_file)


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
