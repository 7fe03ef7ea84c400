"""The sweep callback: a ``-m`` multirun gets one parent run, and each of its jobs logs under it.

``conf/config.yaml`` installs :class:`SweepCallback` as ``hydra.callbacks.uavexp_sweep``. The parent's id
travels in each job's config as ``hydra.job.env_set``, which Hydra applies in the job's own process: on this
machine (basic, joblib), a Ray worker or a SLURM node alike.

A job whose store stays away past ``tracking.outage_limit_s`` leaves a file in the sweep's ``.tracking/``
(:func:`uavexp.cli.jobs.sweep_state`) and the sweep goes on; at its end the driver compares what finished,
then (:func:`undelivered_line`, acted on by the command: Hydra turns a callback's exit into a warning) exits 1
with one line naming those jobs' spool folders.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, read_write

from uavexp import runtime, tracking
from uavexp.config import ExperimentConfig, to_typed


class SweepCallback(Callback):
    """Creates the sweep's parent run at the multirun's start (tag ``uavexp.kind=sweep``); at its end, the
    comparison of the jobs becomes the parent's description and artifacts, and the parent ends FINISHED. A sweep
    whose driver dies is found by dead-run detection (its process tags)."""

    def __init__(self) -> None:
        self.parent: tracking.Run | None = None
        self.state: Path | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Open the sweep's parent run; if it cannot be opened, the command ends here, before any job, in one
        line with exit status 2 (Hydra turns a callback's exception into a warning and launches the jobs
        anyway, which would leave a sweep without its parent: no comparison, no ``resume=``)."""
        from uavexp.cli.compose import die, one_line
        from uavexp.cli.jobs import sweep_state

        _Ended.undelivered = []
        self.state = sweep_state(str(config.hydra.sweep.dir))
        shutil.rmtree(self.state, ignore_errors=True)  # a sweep directory given again: this sweep's notes only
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
        # Every job's config is composed from these overrides (Hydra's load_sweep_config). The driver's id lets
        # a job in a worker of this process stop once this process is gone (runtime.driver_watched).
        with read_write(config.hydra.overrides):
            config.hydra.overrides.hydra.append(f"++hydra.job.env_set.{tracking.PARENT_ENV}={self.parent.run_id}")
            config.hydra.overrides.hydra.append(f"++hydra.job.env_set.{runtime.DRIVER_ENV}='{runtime.driver_id()}'")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self.parent is None:
            return
        from uavexp.cli.compose import one_line

        cfg = to_typed(config)
        try:
            # A server away at the sweep's end is waited for, as a job's end waits (tracking.outage_limit_s).
            tracking.wait_for_store(cfg.tracking.uri, cfg.tracking.outage_limit_s, notes=self.state)
            self._compare(cfg)
        except Exception as e:  # the jobs are done and tracked: a failed comparison does not fail the sweep
            print(f"note: sweep run {self.parent.run_id}: no comparison ({type(e).__name__}: {e})", file=sys.stderr)
        finally:
            try:
                self.parent.end("FINISHED")
            except Exception as e:  # the store away: the next start on it finds the driver gone, marks it FAILED
                why = one_line(e)[:200]
                print(
                    f"note: sweep run {self.parent.run_id} not ended ({why}); the next start on the store marks it "
                    "FAILED (its driver gone)",
                    file=sys.stderr,
                )
            _Ended.undelivered = _undelivered(self.state) if self.state is not None else []

    def _compare(self, cfg: ExperimentConfig) -> None:
        """The comparison of the finished jobs (``uavexp-report``'s table, grouped by overrides less the seed):
        the parent's description, and ``report.md``, ``report.csv``, ``runs.csv`` and ``completion.png``
        as its artifacts under ``report/``."""
        from uavexp.report import study as report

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


class _Ended:
    """What the last sweep of this process left for its command (:func:`undelivered_line`)."""

    undelivered: list[dict[str, Any]] = []


def _undelivered(state: Path) -> list[dict[str, Any]]:
    """The records the sweep's jobs left in ``state`` when the store did not receive theirs, by job."""
    from uavexp.cli.jobs import UNDELIVERED

    found = []
    for path in state.glob(UNDELIVERED.format(job="*")):
        try:
            found.append(json.loads(path.read_text()))
        except (OSError, ValueError):
            continue
    return sorted(found, key=lambda r: int(r.get("job", 0)))


def undelivered_line(prog: str) -> str | None:
    """The one line a sweep's command ends with (exit 1) when jobs kept records the store did not receive;
    None when it received everything."""
    jobs = _Ended.undelivered
    if not jobs:
        return None
    folders = " ".join(str(j["folder"]) for j in jobs)
    numbers = ", ".join(str(j["job"]) for j in jobs)
    return (
        f"{prog}: {len(jobs)} job{'s' if len(jobs) > 1 else ''} of the sweep ({numbers}) kept records the tracking "
        f"store {jobs[0]['uri']} did not receive, in {folders}; deliver them when it is back with: "
        f"uavexp-sync {folders}"
    )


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
