"""The operations of a job's run, on their way to the store through its spool (:mod:`uavexp.tracking.spool`):
one dataclass per kind, each the JSON line of the spool's journal (``pending.jsonl``) that it is kept as.

The lines are those that earlier versions wrote (an object whose ``kind`` names the operation, the same keys),
so that a spool folder they kept still delivers (``uavexp-sync``).

Example:
    >>> op = metrics_op({"loss": 0.5}, step=3)
    >>> line = op.to_json()
    >>> Operation.from_json(line) == op, json.loads(line)["kind"]
    (True, 'batch')
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar


@dataclass
class Operation:
    """What a run gets from its job, on its way to the store: one record of the spool's journal.

    Every kind is a dataclass below; :meth:`to_json` writes the journal's line (a JSON object whose ``kind``
    names it, the same keys as spools of earlier versions wrote, so that a folder they kept still delivers) and
    :meth:`from_json` reads one back. ``uncertain``: a try failed after the request may have left (the store
    checks before it is sent again); ``kept``: the files it carries (:attr:`FILES`, its fields naming local
    paths) are copies in the spool's folder.

    Example:
        >>> op = Operation.from_json('{"kind": "terminate", "status": "FAILED"}')
        >>> op, op.to_json()
        (TerminateOp(uncertain=False, kept=False, status='FAILED'), '{"kind": "terminate", "status": "FAILED"}')
    """

    #: The ``kind`` of its journal line.
    KIND: ClassVar[str] = ""
    #: The fields that name a local file the operation logs (copied into the spool when it is kept).
    FILES: ClassVar[tuple[str, ...]] = ()

    uncertain: bool = field(default=False, kw_only=True)
    kept: bool = field(default=False, kw_only=True)

    def files(self) -> dict[str, str]:
        """The files it carries: field -> local path."""
        return {name: str(getattr(self, name)) for name in self.FILES}

    def carry(self, files: Mapping[str, str]) -> None:
        """Carry ``files`` (field -> path: the copies of :meth:`files`) instead."""
        for name, path in files.items():
            if name not in self.FILES:
                raise ValueError(f"invalid file field {name!r} of a {self.KIND} operation: it has {self.FILES}")
            setattr(self, name, path)

    def _data(self) -> dict[str, Any]:
        """Its own keys of the journal's line, less ``kind`` and the flags."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The journal's object: ``kind``, its keys, and the flags that are set."""
        flags = {name: True for name in ("uncertain", "kept") if getattr(self, name)}
        return {"kind": self.KIND, **self._data(), **flags}

    def to_json(self) -> str:
        """The journal's line (without its newline)."""
        return json.dumps(self.to_dict())

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> Operation:
        """The operation of a journal's object; ValueError for a kind this version does not know."""
        kind = data.get("kind")
        cls = _KINDS.get(str(kind))
        if cls is None:
            raise ValueError(f"unknown tracking operation {kind!r}")
        flags = {"uncertain": bool(data.get("uncertain")), "kept": bool(data.get("kept"))}
        return cls._of(data, flags)

    @staticmethod
    def from_json(line: str) -> Operation:
        """The operation of a journal's line."""
        return Operation.from_dict(json.loads(line))

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> Operation:
        raise NotImplementedError


@dataclass
class CreateOp(Operation):
    """Create the run (the first operation of a run that started in its spool): in ``experiment`` (made, with
    ``description``, if missing), named ``run_name``, tagged ``tags``, started at ``start_time`` (ms)."""

    KIND: ClassVar[str] = "create"

    experiment: str
    run_name: str
    tags: dict[str, str]
    description: str | None = None
    start_time: int | None = None

    def _data(self) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "description": self.description,
            "run_name": self.run_name,
            "tags": dict(self.tags),
            "start_time": self.start_time,
        }

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> CreateOp:
        return cls(
            experiment=str(data["experiment"]),
            run_name=str(data["run_name"]),
            tags={str(k): str(v) for k, v in data["tags"].items()},
            description=data.get("description"),
            start_time=data.get("start_time"),
            **flags,
        )


#: A metric as the journal keeps it: key, value, timestamp (ms), step.
MetricRow = tuple[str, float, int, int]


@dataclass
class BatchOp(Operation):
    """Log metrics, params and tags in one call (MLflow's ``log_batch``). A field that is None is left out of
    its journal line (metrics alone, or params and tags, as :func:`metrics_op` and :func:`batch_op` make)."""

    KIND: ClassVar[str] = "batch"

    metrics: list[MetricRow] | None = None
    params: list[tuple[str, str]] | None = None
    tags: list[tuple[str, str]] | None = None

    def _data(self) -> dict[str, Any]:
        fields = {"metrics": self.metrics, "params": self.params, "tags": self.tags}
        return {key: [list(row) for row in rows] for key, rows in fields.items() if rows is not None}

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> BatchOp:
        metrics = data.get("metrics")
        params, tags = data.get("params"), data.get("tags")
        return cls(
            metrics=None if metrics is None else [(str(k), float(v), int(ts), int(s)) for k, v, ts, s in metrics],
            params=None if params is None else [(str(k), str(v)) for k, v in params],
            tags=None if tags is None else [(str(k), str(v)) for k, v in tags],
            **flags,
        )


@dataclass
class ArtifactOp(Operation):
    """Log the local file ``path`` under ``artifact_path`` (None: the run's root)."""

    KIND: ClassVar[str] = "artifact"
    FILES: ClassVar[tuple[str, ...]] = ("path",)

    path: str
    artifact_path: str | None = None

    def _data(self) -> dict[str, Any]:
        return {"path": self.path, "artifact_path": self.artifact_path}

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> ArtifactOp:
        return cls(path=str(data["path"]), artifact_path=data.get("artifact_path"), **flags)


@dataclass
class ViewOp(Operation):
    """Show the completion columns of obstacle counts ``counts`` in the runs table of the run's experiment
    (``experiment_id``, or the run's own)."""

    KIND: ClassVar[str] = "view"

    counts: list[int]
    experiment_id: str | None = None

    def _data(self) -> dict[str, Any]:
        extra = {} if self.experiment_id is None else {"experiment_id": self.experiment_id}
        return {"counts": list(self.counts), **extra}

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> ViewOp:
        return cls(counts=[int(n) for n in data["counts"]], experiment_id=data.get("experiment_id"), **flags)


@dataclass
class ModelOp(Operation):
    """Log the SB3 zip ``zip`` as the run's pyfunc model, its signature from the observations saved in
    ``observations`` (a ``.npy`` file; :mod:`uavexp.tracking.models`)."""

    KIND: ClassVar[str] = "model"
    FILES: ClassVar[tuple[str, ...]] = ("zip", "observations")

    zip: str
    observations: str

    def _data(self) -> dict[str, Any]:
        return {"zip": self.zip, "observations": self.observations, "files": list(self.FILES)}

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> ModelOp:
        return cls(zip=str(data["zip"]), observations=str(data["observations"]), **flags)


@dataclass
class TerminateOp(Operation):
    """End the run with ``status`` (``FINISHED``, ``FAILED``, ``KILLED``)."""

    KIND: ClassVar[str] = "terminate"

    status: str

    def _data(self) -> dict[str, Any]:
        return {"status": self.status}

    @classmethod
    def _of(cls, data: Mapping[str, Any], flags: dict[str, bool]) -> TerminateOp:
        return cls(status=str(data["status"]), **flags)


_KINDS: dict[str, type[Operation]] = {
    cls.KIND: cls for cls in (CreateOp, BatchOp, ArtifactOp, ViewOp, ModelOp, TerminateOp)
}


def metrics_op(metrics: Mapping[str, float], step: int | None = None) -> BatchOp:
    """The operation of logging ``metrics`` at ``step``, stamped now (as MLflow stamps them).

    >>> metrics_op({"loss": 0.5}, step=3).metrics[0][::3]
    ('loss', 3)
    """
    now = int(time.time() * 1000)
    return BatchOp(metrics=[(k, float(v), now, int(step or 0)) for k, v in metrics.items()])


def batch_op(params: Mapping[str, Any] | None = None, tags: Mapping[str, str] | None = None) -> BatchOp:
    """The operation of logging ``params`` and setting ``tags``.

    >>> batch_op(params={"seed": 1}).to_json()
    '{"kind": "batch", "params": [["seed", "1"]], "tags": []}'
    """
    return BatchOp(
        params=[(k, str(v)) for k, v in (params or {}).items()],
        tags=[(k, str(v)) for k, v in (tags or {}).items()],
    )
