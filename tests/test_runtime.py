"""A job's share of the cores, and the forked workers that spread an evaluation over them."""

from __future__ import annotations

import os
import time

import pytest

from uavexp.runtime import Ahead, ChildError, available_cores, can_fork, fork_map, threads_for

forking = pytest.mark.skipif(not can_fork(), reason="forked workers are Linux-only; elsewhere the plain loop runs")


def test_threads_for_divides_the_cores_among_parallel_jobs():
    assert threads_for(None, 1, cores=8) == 8
    assert threads_for(None, 3, cores=8) == 2
    assert threads_for(None, 16, cores=8) == 1
    assert threads_for(4, 16, cores=8) == 4  # asked for: kept
    assert 1 <= threads_for(None, 1) == available_cores() <= (os.cpu_count() or 1)


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


@forking
def test_fork_map_keeps_the_order_and_uses_the_workers():
    items = list(range(12))
    assert fork_map(lambda x: x * x, items, workers=3) == [x * x for x in items]
    pids = fork_map(lambda _: _pid_after(0.05), items, workers=3)
    assert os.getpid() in pids and len(set(pids)) == 3  # this process works too, beside two forks
    assert fork_map(lambda x: x, [], workers=4) == []
    assert fork_map(lambda _: os.getpid(), [1, 2], workers=1) == [os.getpid()] * 2  # one worker: no fork


@forking
def test_fork_map_raises_the_first_failing_item():
    def fn(x: int) -> int:
        if x in (5, 9):
            raise ValueError(f"bad item {x}")
        return x

    with pytest.raises(ValueError, match="bad item 5"):
        fork_map(fn, list(range(12)), workers=2)


class Unpicklable(Exception):
    def __init__(self) -> None:
        super().__init__("cannot travel")
        self.handle = lambda: None

    def __reduce__(self):  # a lambda inside: pickle refuses it
        return (Unpicklable, (), {"handle": self.handle})


@forking
def test_a_worker_error_that_does_not_pickle_comes_back_as_text():
    def fn(x: int) -> int:
        time.sleep(0.05)
        if os.getpid() != parent:  # whichever items the fork takes
            raise Unpicklable()
        return x

    parent = os.getpid()
    with pytest.raises(ChildError, match="Unpicklable in a worker process: cannot travel"):
        fork_map(fn, [0, 1, 2, 3], workers=2)


@forking
def test_a_worker_that_dies_is_an_error_not_a_hang():
    def fn(x: int) -> int:
        if os.getpid() != parent:
            os._exit(3)
        time.sleep(0.2)
        return x

    parent = os.getpid()
    with pytest.raises(ChildError, match="exit code 3"):
        fork_map(fn, [0, 1, 2], workers=2)


def steps(log: list[int]):
    log.append(os.getpid())
    yield "loaded", os.getpid()
    yield "more"
    return 42


@pytest.mark.parametrize("fork", [True, False])
def test_ahead_gives_the_yields_then_the_return_value(fork):
    log: list[int] = []
    ahead = Ahead(lambda: steps(log), fork=fork)
    first = ahead.next()
    assert first[0] == "loaded"
    assert (first[1] != os.getpid()) == (fork and can_fork()) == ahead.forked
    assert ahead.result() == 42  # the other yields are dropped
    with pytest.raises(ValueError, match="returned"):
        ahead.next()
    assert ahead.result() == 42


def failing():
    yield "ok"
    raise ValueError("invalid model=x.zip: not a model")


@pytest.mark.parametrize("fork", [True, False])
def test_ahead_raises_the_child_error_where_its_value_is_asked(fork):
    ahead = Ahead(failing, fork=fork)
    assert ahead.next() == "ok"
    with pytest.raises(ValueError, match="not a model"):
        ahead.result()


@forking
def test_ahead_close_stops_a_child_the_parent_gave_up_on():
    def forever():
        yield os.getpid()
        while True:
            time.sleep(0.05)

    ahead = Ahead(forever)
    pid = ahead.next()
    ahead.close()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


TORCH_AFTER_THREADS = """
import torch
from uavexp.runtime import Ahead, fork_map
torch.set_num_threads(2)
a = torch.randn(1500, 1500)
for _ in range(3):
    a = torch.linalg.qr(a @ a.T).Q  # OpenMP regions on two threads: the pool exists in this process
def init(_=None):
    w = torch.empty(256, 256)
    torch.nn.init.orthogonal_(w)  # SB3's weight init, where a forked child hung
    return float(w.sum())
def lane():
    yield init()
    return torch.get_num_threads()
ahead = Ahead(lane)
ahead.next()
assert ahead.result() == 1
assert len(fork_map(init, list(range(4)), workers=2)) == 4
print("ok")
"""


@pytest.mark.e2e
@forking
def test_forked_workers_of_a_process_that_ran_torch_on_threads_do_not_hang(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", TORCH_AFTER_THREADS], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]
