"""A job's share of the cores, and the worker processes that spread an evaluation over them."""

from __future__ import annotations

import functools
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from uavexp.runtime import ChildError, Workers, alive, available_cores, start_method, threads_for


def test_threads_for_divides_the_cores_among_parallel_jobs():
    assert threads_for(None, 1, cores=8) == 8
    assert threads_for(None, 3, cores=8) == 2
    assert threads_for(None, 16, cores=8) == 1
    assert threads_for(4, 16, cores=8) == 4  # asked for: kept
    assert 1 <= threads_for(None, 1) == available_cores() <= (os.cpu_count() or 1)


def test_the_start_method_is_explicit_and_never_fork():
    assert start_method() in multiprocessing.get_all_start_methods()
    assert start_method() == ("forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn")


# The functions the workers run: at the module's top level, as a worker receives them pickled.
def _square(x: int) -> int:
    return x * x


def _pid_after(seconds: float, _: object = None) -> int:
    time.sleep(seconds)
    return os.getpid()


def _fail_on(bad: tuple[int, ...], x: int) -> int:
    if x in bad:
        raise ValueError(f"bad item {x}")
    return x


def test_map_keeps_the_order_and_uses_this_process_and_the_workers():
    items = list(range(12))
    with Workers(3) as pool:
        assert pool.map(_square, items) == [x * x for x in items]
        pids = pool.map(functools.partial(_pid_after, 0.05), items)
        assert pool.map(_square, []) == []
    assert os.getpid() in pids and len(set(pids)) == 3  # this process works too, beside two workers
    with Workers(1) as pool:
        assert pool.map(functools.partial(_pid_after, 0.0), [1, 2]) == [os.getpid()] * 2  # one: here


def test_the_workers_are_no_forks_of_this_process():
    """A worker starts from the forkserver (or spawn), so it has none of this process's state."""
    sys.modules[__name__].marker = "set after import"  # type: ignore[attr-defined]
    with Workers(2) as pool:
        seen = pool.submit(_marker).result()
    del sys.modules[__name__].marker  # type: ignore[attr-defined]
    assert seen == "absent"


def _marker() -> str:
    return getattr(sys.modules[__name__], "marker", "absent")


def test_map_raises_the_first_failing_item_by_order():
    with Workers(2) as pool, pytest.raises(ValueError, match="bad item 5"):
        pool.map(functools.partial(_fail_on, (5, 9)), list(range(12)))


def test_submit_runs_in_a_worker_and_gives_its_error():
    with Workers(2) as pool:
        assert pool.submit(_pid_after, 0.0).result() != os.getpid()
        with pytest.raises(ValueError, match="bad item 1"):
            pool.submit(_fail_on, (1,), 1).result()
    with Workers(1) as pool:
        assert pool.submit(_pid_after, 0.0).result() == os.getpid()


def test_a_closure_is_refused_with_what_to_give_instead():
    def local(x: int) -> int:
        return x

    with Workers(2) as pool:
        with pytest.raises(TypeError, match="local cannot run in a worker process: give a function defined"):
            pool.map(local, [1, 2, 3])
        with pytest.raises(TypeError, match="<lambda> cannot run in a worker process"):
            pool.submit(lambda: 1)


class Unpicklable(Exception):
    def __init__(self) -> None:
        super().__init__("cannot travel")
        self.handle = lambda: None

    def __reduce__(self):  # a lambda inside: pickle refuses it
        return (Unpicklable, (), {"handle": self.handle})


def _unpicklable_in(parent: int, x: int) -> int:
    time.sleep(0.05)
    if os.getpid() != parent:  # whichever items a worker takes
        raise Unpicklable()
    return x


def test_a_worker_error_that_does_not_pickle_comes_back_as_text():
    with Workers(2) as pool, pytest.raises(ChildError, match="Unpicklable in a worker process: cannot travel"):
        pool.map(functools.partial(_unpicklable_in, os.getpid()), [0, 1, 2, 3])


def _die_in(parent: int, x: int) -> int:
    if os.getpid() != parent:
        os._exit(3)
    time.sleep(0.2)
    return x


def test_a_worker_that_dies_is_an_error_not_a_hang():
    with Workers(2) as pool, pytest.raises(ChildError, match="ended without its results"):
        pool.map(functools.partial(_die_in, os.getpid()), [0, 1, 2])


def _threads_and_sigint() -> tuple[int, object]:
    import torch

    return torch.get_num_threads(), signal.getsignal(signal.SIGINT)


def test_a_worker_runs_torch_on_one_thread_and_leaves_sigint_to_the_job():
    with Workers(2) as pool:
        threads, sigint = pool.submit(_threads_and_sigint).result()
    assert threads == 1 and sigint == signal.SIG_IGN


SCRIPT = """
import sys, time
sys.path.insert(0, {here!r})
from test_runtime import _pid_after
from uavexp.runtime import Workers
torch_first = {torch_first}
if torch_first:
    import torch
    torch.set_num_threads(2)
    a = torch.randn(1500, 1500)
    for _ in range(3):
        a = torch.linalg.qr(a @ a.T).Q  # OpenMP regions on two threads: the pool exists in this process
pool = Workers(2)
print(pool.submit(_pid_after, 0.0).result(), flush=True)
if torch_first:
    print("ok", flush=True)
else:
    pool.map(_pid_after, [3600, 0])  # a worker busy for an hour, this process waiting for it
"""


def _script(torch_first: bool) -> list[str]:
    here = str(Path(__file__).parent)
    return [sys.executable, "-c", textwrap.dedent(SCRIPT.format(here=here, torch_first=torch_first))]


@pytest.mark.e2e
def test_workers_of_a_process_that_ran_torch_on_threads_start_and_answer(tmp_path):
    proc = subprocess.run(_script(True), capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.split()[-1] == "ok", proc.stderr[-2000:]


@pytest.mark.e2e
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="dying with the parent is Linux's prctl")
def test_a_job_killed_outright_leaves_no_worker_computing(tmp_path):
    proc = subprocess.Popen(_script(False), stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    assert proc.stdout is not None
    worker = int(proc.stdout.readline())
    assert alive(worker)
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 60
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(worker), "the worker computes on for nobody"
