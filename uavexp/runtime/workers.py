"""A job's worker processes: this process and ``n - 1`` others, started on one explicit start method.

:class:`Workers` spreads calls over the job's cores. What a worker runs travels
to it pickled: a function defined at a module's top level (or a
``functools.partial`` of one) and its arguments, never a closure over this
process's memory. The workers start on :func:`start_method`, ``forkserver``
where the system has it (Linux, macOS) and ``spawn`` elsewhere (Windows), as
Stable-Baselines3's ``SubprocVecEnv`` chooses. A forkserver is a fresh,
single-threaded process that imports the modules it is told to preload
(:func:`prestart`) and forks each worker from itself, so a worker never
inherits a thread pool, an open store or a run of the job's process, and no
worker is a fork of a fork. The same code runs on every system.

:meth:`Workers.map` also runs items in this process: the workers take the items
from the front and this process from the back. With one worker the calls run
here, in order, without pickling. An exception of an item is raised here (the
first, by item order), once every item has run. Each worker runs torch on one thread, ignores SIGINT
(the job's process decides what an interrupt means), and ends when the job's
process ends, killed outright too.

Example:
    >>> from operator import neg
    >>> with Workers(2) as pool:
    ...     pool.map(neg, [1, 2, 3]), pool.submit(abs, -4).result()
    ([-1, -2, -3], 4)
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import pickle
import select
import signal
import sys
import threading
import time
import traceback
import types
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


#: Whether this process told its forkserver what to preload (only the first call's modules count).
_preloaded = False


def start_method() -> str:
    """``forkserver`` where the system has it (Linux, macOS), else ``spawn`` (Windows)."""
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def prestart(preload: Sequence[str]) -> None:
    """Start the forkserver now, importing the modules ``preload`` once, so that workers started later begin
    with them loaded (a job calls it first thing: the imports then overlap its own start). Does nothing with
    ``spawn``, or once the forkserver runs."""
    global _preloaded
    if start_method() != "forkserver":
        return
    if not _preloaded:
        multiprocessing.set_forkserver_preload(list(preload))
        _preloaded = True
    multiprocessing.forkserver.ensure_running()


def importing_main() -> bool:
    """Whether this process is a worker that imports the job's main script (a forkserver's or spawn's worker
    does, before it runs anything): a call there that starts a job is a script without a main guard."""
    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


#: What a worker that ended without its results may mean.
_ENDED = (
    "a worker process ended without its results (if the job runs from a script, its top level must be under "
    '`if __name__ == "__main__":`, as the workers import the script again)'
)


class ChildError(RuntimeError):
    """An exception of a worker that could not be sent back as itself: its type, message and traceback; or a
    worker that ended without its results."""


def _portable(error: BaseException) -> BaseException:
    """``error`` if it pickles, else a :class:`ChildError` with its traceback (what a worker can send back)."""
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        text = "".join(traceback.format_exception(error))
        return ChildError(f"{type(error).__name__} in a worker process: {error}\n{text}")


def _call(fn: Callable[..., R], *args: Any) -> tuple[bool, Any]:
    """In a worker: ``(True, fn(*args))``, or ``(False, the exception)`` in a form that pickles."""
    try:
        return True, fn(*args)
    except Exception as e:
        return False, _portable(e)


def _worker_setup(job: int) -> None:
    """First thing in a worker: end when the job's process ``job`` ends, leave SIGINT to it, and run torch on
    one thread (the workers are the job's parallelism, one per core)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_end_with, args=(job,), name="end-with-job", daemon=True).start()
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    else:  # torch imported later starts with one thread
        os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = "1"


def _end_with(job: int) -> None:
    """In a worker's thread: wait for the job's process to end (killed outright too), then end this process,
    so that no worker computes on for nobody. A forkserver's worker is no child of the job, and the
    forkserver lives as long as a worker does: the worker watches the job itself (a pidfd on Linux)."""
    try:
        fd = os.pidfd_open(job)
    except (AttributeError, OSError):  # no pidfd (macOS, old kernels): look every second
        while alive(job):
            time.sleep(1.0)
        os._exit(1)
    select.select([fd], [], [])  # readable once the process has ended
    os._exit(1)


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs; a zombie (ended, not yet reaped by its parent) counts as ended."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:  # no /proc (macOS): it answered the signal
        return True


def _check_picklable(fn: Callable[..., Any]) -> None:
    target = getattr(fn, "func", fn)  # a functools.partial's function
    if isinstance(target, types.FunctionType) and ("<locals>" in target.__qualname__ or target.__name__ == "<lambda>"):
        raise TypeError(
            f"{target.__qualname__} cannot run in a worker process: give a function defined at a module's top "
            "level (the workers receive it pickled)"
        )


class Workers:
    """``n`` processes for the job's work: this one and ``n - 1`` workers (:func:`start_method`), started at
    their first use; with ``here=False``, ``n`` workers and this process only hands out the work (it need not
    import or load what the work needs).

    ``preload``: modules a forkserver imports before it forks the workers (:func:`prestart`). Use it as a
    context manager: leaving the block normally waits for the workers to exit; leaving it on an exception (an
    interrupt too) kills them.
    """

    def __init__(self, n: int, preload: Sequence[str] = (), here: bool = True) -> None:
        self.n = max(1, int(n))
        self.here = here or self.n <= 1
        self._preload = tuple(preload)
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            prestart(self._preload)
            self._pool = ProcessPoolExecutor(
                max_workers=self.n - 1 if self.here else self.n,
                mp_context=multiprocessing.get_context(start_method()),
                initializer=_worker_setup,
                initargs=(os.getpid(),),
            )
        return self._pool

    def submit(self, fn: Callable[..., R], *args: Any) -> Future[R]:
        """``fn(*args)`` in a worker process (here and now with one worker); its result or exception in the
        returned future."""
        done: Future[R] = Future()
        if self.n <= 1:
            try:
                done.set_result(fn(*args))
            except Exception as e:
                done.set_exception(e)
            return done
        _check_picklable(fn)
        future = self._executor().submit(_call, fn, *args)

        def unwrap(f: Future[tuple[bool, Any]]) -> None:
            try:
                ok, value = f.result()
            except BrokenProcessPool:
                done.set_exception(ChildError(_ENDED))
                return
            except BaseException as e:
                done.set_exception(e)
                return
            done.set_result(value) if ok else done.set_exception(value)

        future.add_done_callback(unwrap)
        return done

    def map(self, fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        """``[fn(x) for x in items]``, the items spread over the workers and this process, the results in the
        order of ``items``. Each worker takes the next item from the front when it has done one, this process
        (unless ``here=False``) the next from the back, so that long and short items balance."""
        items = list(items)
        if self.n <= 1 or (self.here and len(items) <= 1):
            return [fn(x) for x in items]
        _check_picklable(fn)
        pool = self._executor()
        lock = threading.Lock()
        ends = [0, len(items) - 1]  # the next item from the front, the next from the back
        outcomes: list[tuple[bool, Any] | None] = [None] * len(items)
        sent: list[tuple[int, Future[tuple[bool, Any]]]] = []

        def take(front: bool) -> int | None:
            if ends[0] > ends[1]:
                return None
            end = 0 if front else 1
            ends[end] += 1 if front else -1
            return ends[end] - (1 if front else -1)

        def feed(_: object = None) -> None:  # a worker is free: it takes the next item from the front
            with lock:
                i = take(front=True)
                if i is None:
                    return
                try:
                    future = pool.submit(_call, fn, items[i])
                except (BrokenProcessPool, RuntimeError):  # broken by a worker's death, or shut down
                    outcomes[i] = (False, ChildError(_ENDED))
                    return
                sent.append((i, future))
            future.add_done_callback(feed)

        for _ in range(self.n - 1 if self.here else self.n):
            feed()
        while self.here:
            with lock:
                i = take(front=False)
            if i is None:
                break
            outcomes[i] = _call(fn, items[i])
        while True:
            with lock:
                pending = [f for _, f in sent if not f.done()]
            if not pending:
                break
            wait(pending)
        for i, future in sent:
            try:
                outcomes[i] = future.result()
            except BrokenProcessPool:
                outcomes[i] = (False, ChildError(_ENDED))
        results: list[Any] = []
        for outcome in outcomes:
            ok, value = outcome  # type: ignore[misc]
            if not ok:
                raise value
            results.append(value)
        return results

    def close(self) -> None:
        """Let the workers exit (their work is done)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def kill(self) -> None:
        """Stop the workers now, their work given up."""
        if self._pool is None:
            return
        pool, self._pool = self._pool, None
        terminate = getattr(pool, "terminate_workers", None)  # Python 3.14
        if terminate is not None:
            terminate()
        else:
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Workers:
        return self

    def __exit__(self, kind: object, error: object, tb: object) -> None:
        self.kill() if kind is not None else self.close()


@contextmanager
def workers_of(workers: int | Workers, preload: Sequence[str] = ()) -> Iterator[Workers]:
    """``workers`` itself (a pool the caller owns and closes), or a new pool of that many processes, closed at
    the block's end."""
    if isinstance(workers, Workers):
        yield workers
        return
    with Workers(workers, preload) as pool:
        yield pool
