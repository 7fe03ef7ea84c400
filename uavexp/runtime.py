"""Process settings of a job: torch threads for the cores it shares, and interrupts that stop it cleanly.

Example:
    >>> threads_for(None, parallel_jobs=1, cores=2), threads_for(None, parallel_jobs=2, cores=2), threads_for(3, 2, 2)
    (2, 1, 3)
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


def threads_for(requested: int | None, parallel_jobs: int, cores: int | None = None) -> int:
    """Torch threads of one job: ``requested``, else this machine's cores divided among the parallel jobs."""
    cores = cores or os.cpu_count() or 1
    return requested or max(1, cores // max(1, parallel_jobs))


def set_threads(requested: int | None, parallel_jobs: int) -> int:
    """Set torch's intra-op threads to :func:`threads_for` (torch's default, all cores per job, oversubscribes a
    sweep); the number set."""
    import torch

    threads = threads_for(requested, parallel_jobs)
    torch.set_num_threads(threads)
    return threads


@contextmanager
def interrupts_as_keyboard_interrupt() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt for the duration.

    SIGINT too: a process started with SIGINT ignored (a launcher or a test
    runner may leave it so, and children inherit it) gets no KeyboardInterrupt
    from Python, and would train on instead of checkpointing and stopping.
    """

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
