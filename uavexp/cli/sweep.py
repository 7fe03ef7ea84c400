"""The sweep callback: a ``-m`` multirun gets one parent run, and each of its jobs logs under it.

``conf/config.yaml`` installs :class:`SweepCallback` as ``hydra.callbacks.uavexp_sweep``. The parent's id
travels in each job's config as ``hydra.job.env_set``, which Hydra applies in the job's own process: on this
machine (basic, joblib), a Ray worker or a SLURM node alike.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, read_write

from uavexp import tracking
from uavexp.config import to_typed


class SweepCallback(Callback):
    """Creates the sweep's parent run at the multirun's start (tag ``uavexp.kind=sweep``) and ends it FINISHED
    at its end; a sweep whose driver dies is found by dead-run detection (its process tags)."""

    def __init__(self) -> None:
        self.parent: tracking.Run | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        cfg = to_typed(config)
        client = tracking.connect(cfg.tracking.uri)
        self.parent = tracking.start_run(
            client,
            cfg.tracking.experiment,
            f"sweep-{Path(str(config.hydra.sweep.dir)).name}",
            "sweep",
            tags={
                "uavexp.overrides": " ".join(config.hydra.overrides.task),
                "uavexp.sweep_dir": str(config.hydra.sweep.dir),
            },
        )
        # Every job's config is composed from these overrides (Hydra's load_sweep_config).
        with read_write(config.hydra.overrides):
            config.hydra.overrides.hydra.append(f"++hydra.job.env_set.{tracking.PARENT_ENV}={self.parent.run_id}")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self.parent is not None:
            self.parent.end("FINISHED")

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        pass
