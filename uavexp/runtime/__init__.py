"""Process settings of a job: its share of the cores (torch threads, worker processes), interrupts that stop it.

A job's share (:func:`threads_for`) is ``train.torch_threads`` where it is set
(a Ray or submitit job: its reserved CPUs), else this machine's cores divided
among the jobs of a sweep that run at once: that many torch threads for
training, and that many processes (:class:`~uavexp.runtime.workers.Workers`)
for the evaluation's episodes and replays.

Example:
    >>> threads_for(None, parallel_jobs=1, cores=2), threads_for(None, parallel_jobs=2, cores=2), threads_for(3, 2, 2)
    (2, 1, 3)
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


def threads_for(requested: int | None, parallel_jobs: int, cores: int | None = None) -> int:
    """Torch threads (and worker processes) of one job: ``requested``, else the cores this process may run on
    (:func:`available_cores`) divided among the parallel jobs."""
    cores = cores or available_cores()
    return requested or max(1, cores // max(1, parallel_jobs))


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it, else the machine's)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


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


#: A sweep's driver, "PID@HOST", in each of its jobs' environment (:func:`driver_watched`).
DRIVER_ENV = "UAVEXP_SWEEP_DRIVER"


def driver_id() -> str:
    """This process as a sweep's driver: "PID@HOST" (:data:`DRIVER_ENV`)."""
    return f"{os.getpid()}@{socket.gethostname()}"


#: Set while no job of this process runs (:func:`driver_watched`).
_IDLE = threading.Event()
_IDLE.set()
#: Set once this process's watch of its driver has started (one per process).
_WATCHING = threading.Event()


@contextmanager
def driver_watched(driver: str | None, poll_s: float = 0.5) -> Iterator[bool]:
    """Run a sweep's job so that it stops once its driver is gone, where a worker process of the driver runs it
    (Hydra's joblib launcher: loky's workers are the driver's children). A driver stopped alone (``kill PID``,
    SIGTERM or SIGKILL) leaves its workers, which would train on for a sweep that nobody drives. Once this
    process is re-parented, a daemon thread (one per process) sends it SIGTERM: the job checkpoints and ends
    its run KILLED (:func:`interrupts_as_keyboard_interrupt`); when no job runs any more, the process exits.
    Yields whether this process is watched: not the driver's own process, nor one on another host or a
    grandchild (Ray's and submitit's jobs, which their own tools end).

    ``driver`` is the driver's :func:`driver_id` (``os.environ[DRIVER_ENV]`` in a sweep's job), or None.

    Example:
        >>> with driver_watched(None) as a, driver_watched(driver_id()) as b, driver_watched("1@elsewhere") as c:
        ...     a, b, c
        (False, False, False)
    """
    pid, _, host = (driver or "").partition("@")
    watched = pid.isdigit() and host == socket.gethostname() and int(pid) == os.getppid()
    if watched and not _WATCHING.is_set():
        _WATCHING.set()

        def watch() -> None:
            while os.getppid() == int(pid):
                time.sleep(poll_s)
            if not _IDLE.is_set():
                os.kill(os.getpid(), signal.SIGTERM)  # the job checkpoints and ends its run
                _IDLE.wait()
            os._exit(128 + signal.SIGTERM)

        threading.Thread(target=watch, name="uavexp-driver-watch", daemon=True).start()
    _IDLE.clear()
    try:
        yield watched
    finally:
        _IDLE.set()


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held for the duration of a block that must not stop half-way, then delivered as they
    would have been (to the handlers in place before the block).

    A write to the tracking store is such a block: an interrupt raised inside SQLite's transaction leaves its
    connection holding the file's lock, so that the job's next write (its checkpoint's tag, its KILLED status)
    waits on a lock that nothing releases. Only the main thread receives signals; elsewhere the block runs as
    it is.

    Example (Python's own SIGINT handler in place, whatever the caller had; ``raise_signal`` delivers to this
    thread, where ``os.kill`` may reach another thread and be handled later):
        >>> before = signal.signal(signal.SIGINT, signal.default_int_handler)
        >>> try:
        ...     with signals_held():
        ...         signal.raise_signal(signal.SIGINT)
        ...         done = True  # reached: the interrupt waits for the block's end
        ... except KeyboardInterrupt:
        ...     print("interrupted after the block:", done)
        ... finally:
        ...     _ = signal.signal(signal.SIGINT, before if before is not None else signal.SIG_DFL)
        interrupted after the block: True
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler is not None and handler != signal.SIG_IGN:  # None: set outside Python, left alone
            previous[sig] = signal.signal(sig, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for signum in dict.fromkeys(held):
            signal.raise_signal(signum)


from uavexp.runtime.workers import (  # noqa: E402
    ChildError,
    Workers,
    alive,
    importing_main,
    prestart,
    start_method,
    workers_of,
)

__all__ = [
    "DRIVER_ENV",
    "ChildError",
    "Workers",
    "alive",
    "available_cores",
    "driver_id",
    "driver_watched",
    "importing_main",
    "interrupts_as_keyboard_interrupt",
    "prestart",
    "set_threads",
    "signals_held",
    "start_method",
    "threads_for",
    "workers_of",
]
