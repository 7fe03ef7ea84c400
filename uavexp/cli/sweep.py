"""The sweep callback: a ``-m`` multirun gets one parent run, and each of its jobs logs under it.

``conf/config.yaml`` installs :class:`SweepCallback` as ``hydra.callbacks.uavexp_sweep``. The parent's id
travels in each job's config as ``hydra.job.env_set``, which Hydra applies in the job's own process: on this
machine (basic, joblib), a Ray worker or a SLURM node alike.
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, read_write

from uavexp import tracking
from uavexp.config import ExperimentConfig, to_typed


class SweepCallback(Callback):
    """Creates the sweep's parent run at the multirun's start (tag ``uavexp.kind=sweep``); at its end, the
    comparison of the jobs becomes the parent's description and artifacts, and the parent ends FINISHED. A sweep
    whose driver dies is found by dead-run detection (its process tags)."""

    def __init__(self) -> None:
        self.parent: tracking.Run | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Open the sweep's parent run; if it cannot be opened, the command ends here, before any job, in one
        line with exit status 2 (Hydra turns a callback's exception into a warning and launches the jobs
        anyway, which would leave a sweep without its parent: no comparison, no ``resume=``)."""
        from uavexp.cli.compose import die, one_line

        try:
            self._open_parent(config)
        except Exception as e:
            prog = Path(sys.argv[0]).name if Path(sys.argv[0]).name.startswith("uavexp-") else "uavexp-train"
            die(prog, f"the sweep cannot open its parent run: {one_line(e)}")

    def _open_parent(self, config: DictConfig) -> None:
        cfg = to_typed(config)
        client = tracking.connect(cfg.tracking.uri)
        overrides = list(config.hydra.overrides.task)
        if cfg.resume:
            self.parent = _resumed_parent(client, cfg.resume, cfg.tracking.experiment, overrides)
        else:
            self.parent = tracking.start_run(
                client,
                cfg.tracking.experiment,
                f"sweep-{Path(str(config.hydra.sweep.dir)).name}",
                "sweep",
                tags={
                    "uavexp.overrides": " ".join(overrides),
                    "uavexp.overrides_json": json.dumps(overrides),
                    "uavexp.sweep_dir": str(config.hydra.sweep.dir),
                },
                description=cfg.tracking.description,
            )
        # Every job's config is composed from these overrides (Hydra's load_sweep_config).
        with read_write(config.hydra.overrides):
            config.hydra.overrides.hydra.append(f"++hydra.job.env_set.{tracking.PARENT_ENV}={self.parent.run_id}")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self.parent is None:
            return
        cfg = to_typed(config)
        try:
            # A server away at the sweep's end is waited for, as its jobs wait (tracking.outage_limit_s).
            tracking.connect(cfg.tracking.uri, wait_s=cfg.tracking.outage_limit_s)
            self._compare(cfg)
        except Exception as e:  # the jobs are done and tracked: a failed comparison does not fail the sweep
            print(f"note: sweep run {self.parent.run_id}: no comparison ({type(e).__name__}: {e})", file=sys.stderr)
        finally:
            self.parent.end("FINISHED")

    def _compare(self, cfg: ExperimentConfig) -> None:
        """The comparison of the finished jobs (``uavexp-report``'s table, grouped by overrides less the seed):
        the parent's description, and ``report.md``, ``report.csv``, ``runs.csv`` and ``completion.png``
        as its artifacts under ``report/``."""
        from uavexp import report

        assert self.parent is not None
        try:
            runs = report.load_runs(cfg.tracking.uri, cfg.tracking.experiment, parent=self.parent.run_id)
        except ValueError:  # no job finished: nothing to compare
            return
        source = (
            f"The finished jobs of this sweep ({len(runs)} runs), compared as "
            f"`uavexp-report experiment={cfg.tracking.experiment}` compares the experiment's runs."
        )
        with tempfile.TemporaryDirectory() as tmp:
            markdown = report.write_report(
                runs, Path(tmp), cfg.tracking.experiment, source, figures=False, uri=cfg.tracking.uri, heldout=False
            )  # the sweep's own jobs: not the experiment's other evaluations
            for path in sorted(Path(tmp).iterdir()):
                self.parent.log_artifact(path, "report")
        self.parent.set_tag(tracking.NOTE_TAG, _fit_note(markdown))

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        pass


def _resumed_parent(client: tracking.Client, run_id: str, experiment: str, overrides: list[str]) -> tracking.Run:
    """Sweep ``run_id`` made RUNNING again under this driver, for ``uavexp-train -m ... resume=<run_id>``; the
    command line's error (exit 2) if it is no sweep's parent, another driver runs it, or the overrides differ."""
    from uavexp.cli.compose import die
    from uavexp.cli.jobs import job_key, running_in

    try:
        record = tracking.get_run(client, run_id)
    except ValueError:
        die("uavexp-train", f"invalid resume={run_id!r}: no such run in {client.tracking_uri}")
    kind = record.tags.get("uavexp.kind")
    if kind != "sweep":
        die(
            "uavexp-train",
            f"invalid resume={run_id!r}: run {run_id} is a {kind or 'foreign'} run, not a sweep's parent "
            "(resume a single run without -m)",
        )
    tracking.mark_dead_runs_failed(client, record.experiment_id)  # the killed driver's parent and jobs
    record = tracking.get_run(client, run_id)
    if record.status == "RUNNING":
        die("uavexp-train", f"invalid resume={run_id!r}: the sweep is still running ({running_in(record)})")
    stored = record.tags.get("uavexp.overrides_json")
    before = json.loads(stored) if stored else record.tags.get("uavexp.overrides", "").split()
    if job_key(before) != job_key(overrides):
        die(
            "uavexp-train",
            f"invalid resume={run_id!r}: the sweep ran with the overrides '{job_key(before)}', this command has "
            f"'{job_key(overrides)}'; give the same ones",
        )
    client.update_run(run_id, status="RUNNING")
    for key, value in tracking.process_tags().items():  # this driver's, for dead-run detection
        client.set_tag(run_id, key, value)
    return tracking.Run(client, run_id)


#: MLflow keeps tag values of up to 8000 characters.
_NOTE_LIMIT = 7800


def _fit_note(markdown: str) -> str:
    """``markdown`` as a run description: images named as the artifacts they are (a description cannot show
    them), cut at a section if too long (the whole is in ``report/report.md``)."""
    markdown = re.sub(r"!\[([^\]]*)\]\(([^)]+)\)", r"(\1: the artifact `report/\2`)", markdown)
    if len(markdown) <= _NOTE_LIMIT:
        return markdown
    tail = "\n\n(Shortened: the whole comparison is the artifact `report/report.md`.)\n"
    cut = markdown[: _NOTE_LIMIT - len(tail)]
    return cut[: cut.rfind("\n## ")] + tail if "\n## " in cut else cut[: cut.rfind("\n")] + tail
