"""A job's failures as the command's exit, its run ended through the :class:`~uavexp.cli.jobs.JobRun` that the
job opened it into: user errors in one line (status 2), interruption as the run KILLED with its checkpoint kept
(status 130), a store away past ``tracking.outage_limit_s`` in one line naming the run's spool (status 1; in a
sweep, the sweep goes on to its next jobs and its driver exits 1 at the end, :mod:`uavexp.cli.sweep`).

Example:
    >>> guarded("uavexp-eval", lambda: 1.5, run=JobRun())
    1.5
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from uavexp import tracking
from uavexp.cli.compose import die, one_line
from uavexp.cli.jobs import UNDELIVERED, Job, JobRun, UserError


def guarded(prog: str, body: Callable[[], Any], job: Job | None = None, run: JobRun | None = None) -> Any:
    """Run ``body``: user errors in one line (exit 2), interruption marks the job's run ``run`` KILLED (exit
    130), a store away past the limit in one line naming the run's spool (exit 1; in a sweep, NaN: the sweep
    goes on). ``run`` is the :class:`JobRun` that ``body``'s job opens its run into."""
    run = run if run is not None else JobRun()
    try:
        return body()
    except tracking.TrackingUnavailable as e:
        # The store is away: the run's end waits in its spool with the rest, for uavexp-sync.
        run_id = run.abandon("FAILED")
        then = ""
        if prog == "uavexp-train" and run_id and not tracking.is_local(run_id):
            then = f"; then continue it with: uavexp-train resume={run_id}"
        print(f"{prog}: {e}{then}", file=sys.stderr)
        state = job.sweep_state if job is not None else None
        if state is None:
            sys.exit(1)
        # A SystemExit would end the sweep: its driver exits 1 at its end instead.
        _note_undelivered(state, job.num if job is not None else 0, e)
        return math.nan
    except (UserError, ValueError) as e:
        _end(prog, run, "FAILED")
        die(prog, one_line(e))
    except KeyboardInterrupt:
        run_id = _end(prog, run, "KILLED")
        if run_id is not None:
            print(
                f"{prog}: interrupted; run {run_id} marked KILLED, checkpoint kept; "
                f"continue with: uavexp-train resume={run_id}",
                file=sys.stderr,
            )
        sys.exit(130)
    except BaseException:
        _end(prog, run, "FAILED")
        raise


def _end(prog: str, run: JobRun, status: str) -> str | None:
    """End the job's run with ``status``; if the store stays away, its end is kept in the spool (one line)."""
    try:
        return run.end(status)
    except tracking.TrackingUnavailable as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return None


def _note_undelivered(state: Path, job: int, error: tracking.TrackingUnavailable) -> None:
    state.mkdir(parents=True, exist_ok=True)
    record = {"job": job, "folder": str(error.directory), "uri": error.uri, "seconds": error.seconds}
    (state / UNDELIVERED.format(job=job)).write_text(json.dumps(record) + "\n")
