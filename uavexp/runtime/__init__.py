"""Process settings of a job: its share of the cores (torch threads, worker processes), interrupts that stop it.

A job's share (:func:`threads_for`) is ``train.torch_threads`` where it is set
(a Ray or submitit job: its reserved CPUs), else this machine's cores divided
among the jobs of a sweep that run at once: that many torch threads for
training, and that many processes (:func:`fork_map`, :class:`Ahead`) for the
evaluation's episodes and replays. Forking is used on Linux only (elsewhere,
and with one core, the same calls run in this process, in the same order).

Example:
    >>> threads_for(None, parallel_jobs=1, cores=2), threads_for(None, parallel_jobs=2, cores=2), threads_for(3, 2, 2)
    (2, 1, 3)
    >>> fork_map(lambda x: x * x, [1, 2, 3], workers=2)
    [1, 4, 9]
    >>> def steps():
    ...     yield "loaded"
    ...     return 42
    >>> ahead = Ahead(steps, fork=True)
    >>> ahead.next(), ahead.result()
    ('loaded', 42)
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
import traceback
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import contextmanager
from multiprocessing.connection import Connection
from typing import Any, Generic, TypeVar

T = TypeVar("T")
R = TypeVar("R")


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


def can_fork() -> bool:
    """Whether :func:`fork_map` and :class:`Ahead` fork: on Linux, where a forked child shares the parent's
    memory (the loaded model, the worlds) without pickling it; macOS's system libraries are not fork-safe."""
    return sys.platform.startswith("linux")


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


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held for the duration of a block that must not stop half-way, then delivered as they
    would have been (to the handlers in place before the block).

    A write to the tracking store is such a block: an interrupt raised inside SQLite's transaction leaves its
    connection holding the file's lock, so that the job's next write (its checkpoint's tag, its KILLED status)
    waits on a lock that nothing releases. Only the main thread receives signals; elsewhere the block runs as
    it is.

    Example:
        >>> import os
        >>> try:
        ...     with signals_held():
        ...         os.kill(os.getpid(), signal.SIGINT)
        ...         done = True  # reached: the interrupt waits for the block's end
        ... except KeyboardInterrupt:
        ...     print("interrupted after the block:", done)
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


def _child_setup(parent: int) -> None:
    """First thing in a forked worker: die with its parent, and one torch thread if torch is loaded.

    One thread: a parent that ran torch on several threads forks its OpenMP pool's state but not its
    threads, and a parallel region in the child would wait for them forever. The workers are the
    parallelism (one per core); inside each, torch runs single-threaded.
    """
    _die_with_parent(parent)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _die_with_parent(parent: int) -> None:
    """In a forked worker: be killed when the process that forked it dies (Linux's ``PR_SET_PDEATHSIG``), so
    that a parent killed outright leaves no worker computing for nobody."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the call took effect
        os._exit(1)


class ChildError(RuntimeError):
    """An exception of a forked worker that could not be sent back as itself: its type, message and traceback."""


def _portable(error: BaseException) -> BaseException:
    """``error`` if it pickles, else a :class:`ChildError` with its traceback (what a child can send back)."""
    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        text = "".join(traceback.format_exception(error))
        return ChildError(f"{type(error).__name__} in a worker process: {error}\n{text}")


def fork_map(fn: Callable[[T], R], items: Sequence[T], workers: int) -> list[R]:
    """``[fn(x) for x in items]`` on ``workers`` processes: this one and ``workers - 1`` forked children.

    Each process takes the next item not yet taken (a shared counter), so that long and short items balance;
    the results come back pickled, in the order of ``items``. ``fn`` and the items are not pickled: the
    children are forks of this process. An exception of any item is raised here (the first, by item order).
    With one worker, one item or no fork (:func:`can_fork`), it is the plain loop.
    """
    workers = min(workers, len(items))
    if workers <= 1 or not can_fork():
        return [fn(x) for x in items]
    ctx = multiprocessing.get_context("fork")
    counter = ctx.Value("i", 0)

    def take() -> int:
        with counter.get_lock():
            i = int(counter.value)
            counter.value = i + 1
        return i

    def work() -> list[tuple[int, bool, Any]]:
        done: list[tuple[int, bool, Any]] = []
        while (i := take()) < len(items):
            try:
                done.append((i, True, fn(items[i])))
            except Exception as e:
                done.append((i, False, _portable(e)))
        return done

    parent = os.getpid()

    def child(send: Connection) -> None:
        _child_setup(parent)
        try:
            send.send(work())
        except KeyboardInterrupt:  # the parent, in the same process group, was interrupted too: it reports
            os._exit(130)
        send.close()

    pipes, children = [], []
    for _ in range(workers - 1):
        recv, send = ctx.Pipe(duplex=False)
        p = ctx.Process(target=child, args=(send,), daemon=True)
        p.start()
        send.close()
        pipes.append(recv)
        children.append(p)
    try:
        done = work()
        for recv, p in zip(pipes, children):
            try:
                done += recv.recv()
            except EOFError:
                p.join()
                raise ChildError(f"a worker process ended without its results (exit code {p.exitcode})") from None
            p.join()
    finally:
        for p in children:
            if p.is_alive():
                p.terminate()
    results: list[Any] = [None] * len(items)
    for i, ok, value in sorted(done, key=lambda d: d[0]):
        if not ok:
            raise value
        results[i] = value
    return results


class Ahead(Generic[T]):
    """A generator run ahead of this process, in a forked child, while this one does other work.

    ``gen()`` yields what the parent needs early (say, that a model loaded) and returns the rest; :meth:`next`
    gives the next yielded value, :meth:`result` the return value, each waiting for it; an exception in the
    child is raised there. With ``fork=False`` (or no fork, :func:`can_fork`), the generator runs in this
    process when they are called: the same values, one after the other.
    """

    def __init__(self, gen: Callable[[], Generator[Any, None, T]], fork: bool = True) -> None:
        self._process: Any = None
        self._gen: Generator[Any, None, T] | None = None
        self._done = False
        self._value: Any = None
        if not (fork and can_fork()):
            self._gen = gen()
            return
        ctx = multiprocessing.get_context("fork")
        self._recv, send = ctx.Pipe(duplex=False)

        parent = os.getpid()

        def child() -> None:
            _child_setup(parent)
            g = gen()
            try:
                while True:
                    send.send(("yield", next(g)))
            except StopIteration as stop:
                send.send(("return", stop.value))
            except BaseException as e:  # KeyboardInterrupt too: the parent decides what it means
                send.send(("raise", _portable(e)))

        # Not a daemon: the child forks workers of its own (fork_map); close() stops it if the parent gives up.
        self._process = ctx.Process(target=child)
        self._process.start()
        send.close()

    @property
    def forked(self) -> bool:
        """Whether the generator runs in a forked child (else here, on demand)."""
        return self._gen is None

    def _receive(self) -> tuple[str, Any]:
        if self._gen is not None:
            try:
                return "yield", next(self._gen)
            except StopIteration as stop:
                return "return", stop.value
        try:
            kind, value = self._recv.recv()
        except EOFError:
            self._process.join()
            raise ChildError(f"the worker process ended early (exit code {self._process.exitcode})") from None
        if kind == "raise":
            self.close()
            raise value
        return kind, value

    def next(self) -> Any:
        """The generator's next yielded value; ValueError if it has returned."""
        kind, value = ("return", self._value) if self._done else self._receive()
        if kind == "return":
            self._done, self._value = True, value
            raise ValueError("the generator has returned; its value is result()")
        return value

    def result(self) -> T:
        """The generator's return value (the values it still yields are dropped)."""
        while not self._done:
            kind, value = self._receive()
            if kind == "return":
                self._done, self._value = True, value
        self.close()
        return self._value

    def close(self) -> None:
        """Stop the child if it still runs (a parent that gave up on it)."""
        if self._process is not None:
            if self._process.is_alive() and not self._done:
                self._process.terminate()
            self._process.join()
            self._process = None
