"""Shared helpers for the uavexp test suite.

Everything here is an independent reference or a convenience builder: the
references (box containment, axis-aligned segment collision, brute-force ray
marching, the rotor power formula) are written from the model's documentation
(docs/model.md), not from the package's geometry or energy code.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import runner_helpers

import uavexp  # noqa: F401  (registers uavexp/UAVNav-v0)
from uavexp.envs.uav_env import UAVNavEnv

ENV_ID = "uavexp/UAVNav-v0"


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist (``-n N``), each worker takes its own share of the cores, and every process its tests
    start inherits it (uavexp sizes torch threads and worker processes by the cores it may run on). With more
    workers than cores (the full suite's ``-n 4`` on two), workers share a core, one thread each.

    Without it, two workers' jobs each take all the cores: two torch thread pools on two cores, whose threads
    wait on each other, made one short training 40x slower (3 ms per small linear layer) and the full suite
    half an hour.
    """
    worker, count = os.environ.get("PYTEST_XDIST_WORKER", ""), int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if worker.startswith("gw") and count > 1 and hasattr(os, "sched_setaffinity"):
        cores, index = sorted(os.sched_getaffinity(0)), int(worker[2:])
        os.sched_setaffinity(0, cores[index::count] if len(cores) >= count else [cores[index % len(cores)]])
    if not worker:
        _start_compiling_the_searches(config)


#: Runs each search compiled with numba once: the guided observation's (uavexp.experiment.warm) and the
#: space-time oracle's (the doctest of uavexp.sim.spacetime).
_SEARCHES = """
import numpy as np
import uavexp.experiment.warm
from uavexp.sim.config import WorldConfig
from uavexp.sim.spacetime import search
wall = np.array([190.0, 0.0, 210.0, 1000.0, 200.0]).reshape(5, 1, 1)
search(np.array([100.0, 100.0, 50.0]), wall, np.zeros((2, 1, 1)), WorldConfig(n_obstacles=1), np.full(7, 100.0),
       1e6, 1e6, None, np.array([300.0, 100.0, 50.0]), np.zeros((0, 3)), 40)
"""


#: The lock file that the searches' compilation holds (:func:`_start_compiling_the_searches`), in the
#: environment of pytest-xdist's workers.
COMPILE_LOCK_ENV = "UAVEXP_TESTS_COMPILE_LOCK"


def _start_compiling_the_searches(config: pytest.Config) -> None:
    """Before any worker starts (in the controller of ``-n N``, or the one process): numba's on-disk cache of
    the searches filled once. In a fresh clone every process that needs a search compiled it until one had
    written the cache, 12 s of CPU each on two cores; with the cache there, this costs a second and a half.

    The compilation runs beside the workers' collection (their imports), not before it: it holds an exclusive
    lock on a file until it ends, and each process waits for that lock before its first test of tests/
    (:func:`_the_searches_are_compiled`; the package's doctests, which this conftest's fixtures do not reach,
    are collected after them). A compilation that fails fails the session (:func:`pytest_sessionfinish`)."""
    import fcntl
    import tempfile

    root = Path(__file__).resolve().parents[1]
    fd, lock = tempfile.mkstemp(prefix="uavexp-tests-compile-", suffix=".lock")
    fcntl.flock(fd, fcntl.LOCK_EX)  # the child inherits the locked file: the lock lasts until it exits
    proc = subprocess.Popen(
        [sys.executable, "-c", _SEARCHES], cwd=root, env={**os.environ, "PYTHONPATH": str(root)}, pass_fds=(fd,)
    )
    os.close(fd)
    os.environ[COMPILE_LOCK_ENV] = lock
    config.stash[_COMPILING] = proc


_COMPILING = pytest.StashKey[subprocess.Popen]()


@pytest.fixture(scope="session", autouse=True)
def _the_searches_are_compiled() -> None:
    """Each test process's first test waits for the searches' compilation to end (an event: its lock)."""
    lock = os.environ.get(COMPILE_LOCK_ENV)
    if lock is None or not os.path.exists(lock):
        return
    import fcntl

    with open(lock) as f:
        fcntl.flock(f, fcntl.LOCK_SH)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """The compilation's end checked in the process that started it: a failure fails the session."""
    proc = session.config.stash.get(_COMPILING, None)
    if proc is None:
        return
    code = proc.wait()
    os.unlink(os.environ.pop(COMPILE_LOCK_ENV))
    if code != 0:
        print(f"\nthe searches' compilation (tests/conftest.py) failed with exit {code}", file=sys.stderr)
        session.exitstatus = pytest.ExitCode.INTERNAL_ERROR


@pytest.fixture(autouse=True)
def _the_fast_tier_starts_no_process(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """A test not marked ``e2e`` or ``slow`` runs in the fast tier, which starts no process: starting one fails
    it, naming the marker it needs."""
    if request.node.get_closest_marker("e2e") or request.node.get_closest_marker("slow"):
        return
    import subprocess

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError(f"{request.node.nodeid} starts a process: mark it @pytest.mark.e2e")

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)


# Actions (public contract): 0 up(+z), 1 down(-z), 2 forward(+x), 3 backward(-x), 4 left(+y), 5 right(-y), 6 hover.
UP, DOWN, FORWARD, BACKWARD, LEFT, RIGHT, HOVER = range(7)
UNIT_MOVES = {
    UP: (0.0, 0.0, 1.0),
    DOWN: (0.0, 0.0, -1.0),
    FORWARD: (1.0, 0.0, 0.0),
    BACKWARD: (-1.0, 0.0, 0.0),
    LEFT: (0.0, 1.0, 0.0),
    RIGHT: (0.0, -1.0, 0.0),
    HOVER: (0.0, 0.0, 0.0),
}
STRIDE_M = 10.0
GOAL_RADIUS_M = 10.0
R_FOV_M = 100.0
N_RAYS = 16

INFO_TYPES: dict[str, Any] = {
    "outcome": (type(None), str),
    "battery": float,
    "energy_used_j": float,
    "distance_m": float,
    "task": str,
    "charges": int,
    "position": list,
    "wind": list,
}
OUTCOMES = ("success", "collision", "low_battery", "stuck")

# Zeng, Xu, Zhang (2019) constants as given in docs/model.md, 'Energy model'.
P0_W, PI_W, U_TIP, V0, D0, RHO, SOLIDITY, AREA = 79.86, 88.63, 120.0, 4.03, 0.6, 1.225, 0.05, 0.503


def ref_rotor_power(v: float) -> float:
    """P(V) written out from docs/model.md, 'Energy model', scalar Python math only."""
    blade = P0_W * (1 + 3 * v**2 / U_TIP**2)
    induced = PI_W * math.sqrt(math.sqrt(1 + v**4 / (4 * V0**4)) - v**2 / (2 * V0**2))
    parasite = 0.5 * D0 * RHO * SOLIDITY * AREA * v**3
    return blade + induced + parasite


P_HOVER_W = ref_rotor_power(0.0)
P_MOVE_W = ref_rotor_power(10.0)
#: The 'paper' battery preset: a full battery flies 3000 m at 10 m/s.
PAPER_CAPACITY_J = 3000.0 / 10.0 * P_MOVE_W


def scenario(**overrides: Any) -> dict[str, Any]:
    """An explicit scenario dict: no obstacles, UAV in the middle, CS and target far away."""
    spec: dict[str, Any] = {
        "start": [500.0, 500.0, 80.0],
        "target": [900.0, 900.0, 80.0],
        "charging_station": [100.0, 100.0, 80.0],
        "obstacles": [],
        "battery": 0.5,
    }
    spec.update(overrides)
    return spec


def make_env(**kwargs: Any) -> UAVNavEnv:
    """The bare single env (no gym.make wrappers), for fast loops."""
    return UAVNavEnv(**kwargs)


def reset_to(env: UAVNavEnv, **overrides: Any):
    """Reset ``env`` to :func:`scenario` with ``overrides``."""
    return env.reset(options={"scenario": scenario(**overrides)})


def as_boxes(obstacles: Any) -> np.ndarray:
    """[x_min, y_min, length_x, width_y, height] rows -> [x_min, y_min, x_max, y_max, height] rows."""
    o = np.asarray(obstacles, dtype=float).reshape(-1, 5)
    return np.stack([o[:, 0], o[:, 1], o[:, 0] + o[:, 2], o[:, 1] + o[:, 3], o[:, 4]], axis=1)


def ref_inside(boxes: np.ndarray, p: Any) -> bool:
    """Point inside some box: closed footprint, strictly below the (open) roof."""
    x, y, z = (float(c) for c in p)
    b = np.asarray(boxes).reshape(-1, 5)
    return bool(np.any((b[:, 0] <= x) & (x <= b[:, 2]) & (b[:, 1] <= y) & (y <= b[:, 3]) & (z < b[:, 4])))


def ref_axis_segment_hits(boxes: np.ndarray, p: Any, q: Any, pad: float = 0.0) -> bool:
    """Exact collision of an axis-aligned segment p->q with closed boxes below their roofs.

    An axis-aligned segment is the product of three intervals, so it meets a box
    iff the intervals overlap on every axis; in z the box is [0, height).
    ``pad`` widens (or, negative, shrinks) the footprints.
    """
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    b = np.asarray(boxes).reshape(-1, 5)
    return bool(
        np.any(
            (lo[0] <= b[:, 2] + pad)
            & (hi[0] >= b[:, 0] - pad)
            & (lo[1] <= b[:, 3] + pad)
            & (hi[1] >= b[:, 1] - pad)
            & (lo[2] < b[:, 4])
        )
    )


def ref_sensors(
    boxes: np.ndarray, pos: Any, n_rays: int = N_RAYS, r_max: float = R_FOV_M, step: float = 0.05
) -> np.ndarray:
    """Brute-force range readings: march each horizontal ray in ``step`` metres.

    Ray i points at i*360/n_rays degrees counter-clockwise from +x, at the UAV's
    altitude; only boxes taller than the UAV block; the reading is the first
    sample inside a closed footprint, capped at ``r_max``.
    """
    x, y, z = (float(c) for c in pos)
    b = np.asarray(boxes).reshape(-1, 5)
    b = b[b[:, 4] > z]
    out = np.full(n_rays, float(r_max))
    if len(b) == 0:
        return out
    t = np.arange(0.0, r_max + step / 2, step)
    for i in range(n_rays):
        a = math.radians(i * 360.0 / n_rays)
        px = x + t * math.cos(a)
        py = y + t * math.sin(a)
        hit = (
            (px[:, None] >= b[None, :, 0])
            & (px[:, None] <= b[None, :, 2])
            & (py[:, None] >= b[None, :, 1])
            & (py[:, None] <= b[None, :, 3])
        ).any(axis=1)
        if hit.any():
            out[i] = min(t[hit.argmax()], r_max)
    return out


def footprint_distance(boxes: np.ndarray, px: float, py: float, z: float) -> float:
    """Chebyshev distance of (px, py) to the nearest closed footprint of a box taller than z (inf if none)."""
    b = np.asarray(boxes).reshape(-1, 5)
    b = b[b[:, 4] > z]
    if len(b) == 0:
        return math.inf
    dx = np.maximum(np.maximum(b[:, 0] - px, px - b[:, 2]), 0.0)
    dy = np.maximum(np.maximum(b[:, 1] - py, py - b[:, 3]), 0.0)
    return float(np.min(np.maximum(dx, dy)))


def assert_sensors_match_reference(
    sensors: np.ndarray, boxes: np.ndarray, pos: Any, step: float = 0.05, n_rays: int = N_RAYS
) -> int:
    """Compare readings with :func:`ref_sensors`; returns how many rays needed the grazing exception.

    A marching sample inside a box is a certain hit, so a reading may never
    exceed the reference (plus float32 slack). A reading more than one step
    short of the reference is only allowed when the reference marched past a
    corner thinner than a step: then the reading's hit point must lie on the
    footprint of a box taller than the UAV.
    """
    ref = ref_sensors(boxes, pos, n_rays=n_rays, step=step)
    slack = 1e-4
    grazing = 0
    for i in range(n_rays):
        s = float(sensors[i])
        assert 0.0 <= s <= R_FOV_M + slack, (i, s)
        assert s <= ref[i] + slack, f"ray {i} at {pos}: reading {s} beyond the first marched hit {ref[i]}"
        if s < ref[i] - step - slack:
            a = math.radians(i * 360.0 / n_rays)
            d = footprint_distance(boxes, pos[0] + s * math.cos(a), pos[1] + s * math.sin(a), pos[2])
            assert d <= 1e-4, f"ray {i} at {pos}: reading {s} hits nothing (reference {ref[i]})"
            grazing += 1
    return grazing


@pytest.fixture
def env() -> UAVNavEnv:
    e = make_env()
    yield e
    e.close()


def check_info_contract(info: dict) -> None:
    """Exactly the contract's keys, with the right types."""
    assert set(info) == set(INFO_TYPES), sorted(info)
    for key, typ in INFO_TYPES.items():
        assert isinstance(info[key], typ), (key, type(info[key]))
    assert not isinstance(info["charges"], bool)
    assert info["outcome"] is None or info["outcome"] in OUTCOMES
    assert info["task"] in ("target", "charge")
    assert len(info["position"]) == 3 and all(isinstance(c, float) for c in info["position"])
    assert len(info["wind"]) == 3 and all(isinstance(c, float) for c in info["wind"])


#: Small worlds, where a random walk meets walls, obstacles, the CS and an empty battery.
SMALL_WORLD = {
    "size_m": 150.0,
    "h_max_m": 60.0,
    "obstacle_size_min_m": 10.0,
    "obstacle_size_max_m": 40.0,
    "obstacle_height_min_m": 5.0,
    "obstacle_height_max_m": 80.0,
    "battery_preset": "literal",
    "max_steps": 60,
}


@pytest.fixture
def mlflow_server(tmp_path):
    """A local `mlflow server` on 127.0.0.1 and a free port, backed by a temporary SQLite file: (URL, backend URI)."""
    with runner_helpers.mlflow_server(tmp_path) as server:
        yield server
