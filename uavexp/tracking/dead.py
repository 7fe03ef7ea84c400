"""Dead-run detection: a run left RUNNING by a process that is gone (a hard kill) is marked FAILED.

Every run records the host and pid of its process (:func:`uavexp.tracking.provenance.process_tags`);
the next start on the same store and host finds the runs whose process has ended.

Example:
    >>> import os
    >>> alive(os.getpid())
    True
"""

from __future__ import annotations

import os
import socket
from typing import TYPE_CHECKING

from uavexp.runtime import alive

if TYPE_CHECKING:
    from mlflow.tracking import MlflowClient


def mark_dead_runs_failed(client: MlflowClient, experiment_id: str) -> list[str]:
    """RUNNING runs of this host whose process is gone (a hard kill) become FAILED; returns their ids."""
    host = socket.gethostname()
    dead = []
    for run in client.search_runs([experiment_id], filter_string="attributes.status = 'RUNNING'", max_results=1000):
        tags = run.data.tags
        if tags.get("uavexp.host") != host or not tags.get("uavexp.pid", "").isdigit():
            continue
        pid = int(tags["uavexp.pid"])
        if pid == os.getpid() or alive(pid):
            continue
        client.set_tag(run.info.run_id, "uavexp.failure", f"process {pid} on {host} ended without closing the run")
        client.set_terminated(run.info.run_id, "FAILED")
        dead.append(run.info.run_id)
    return dead
