"""World sampling and explicit scenarios.

A :class:`Scenario` is one world: obstacles, start, target, charging station
and initial battery. :func:`sample_scenario` draws one from a world config
with a given generator; :func:`parse_scenario` validates a user's dict (the
``reset(options={"scenario": ...})`` contract).

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> s = sample_scenario(np.random.default_rng(0), WorldConfig(n_obstacles=5))
    >>> s.obstacles.shape
    (5, 5)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavexp.sim.config import MAX_GROUND_FILL, WorldConfig
from uavexp.sim.geometry import columns, points_in_boxes, to_boxes

SCENARIO_KEYS = ("start", "target", "charging_station", "obstacles", "battery")
_PLACEMENT_TRIES = 200


@dataclass(frozen=True)
class Scenario:
    """One world. ``obstacles`` rows are ``[x_min, y_min, length_x, width_y, height]``.

    ``battery`` is the initial charge as a fraction of capacity; None means
    "draw it uniformly from [b_min, b]" (Sec. IV).
    """

    obstacles: np.ndarray
    start: np.ndarray
    target: np.ndarray
    charging_station: np.ndarray
    battery: float | None = None

    @property
    def boxes(self) -> np.ndarray:
        return to_boxes(self.obstacles)


def _overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Footprints (k, 4) versus (m, 4) ``[x0, y0, x1, y1]`` -> (k, m): overlap with positive area."""
    return (
        (a[:, None, 0] < b[None, :, 2])
        & (b[None, :, 0] < a[:, None, 2])
        & (a[:, None, 1] < b[None, :, 3])
        & (b[None, :, 1] < a[:, None, 3])
    )


@functools.lru_cache(maxsize=64)
def _below_diagonal(k: int) -> np.ndarray:
    """(k, k) True strictly below the diagonal: ``np.tril(m, -1)`` is ``m & _below_diagonal(k)``."""
    m = np.tri(k, k, -1, dtype=bool)
    m.flags.writeable = False
    return m


def sample_obstacles(rng: np.random.Generator, world: WorldConfig, n: int) -> np.ndarray:
    """``n`` non-overlapping boxes, sizes uniform in the config's ranges, as obstacle rows.

    Candidates are drawn in batches; one is kept if it overlaps no earlier
    candidate of its batch and no kept box. After many rounds without room the
    remaining boxes are drawn at the minimum footprint, which fits under the
    config's fill limit.
    """
    w, s_min, s_max = world.size_m, world.obstacle_size_min_m, world.obstacle_size_max_m
    if n > 0:
        # Many boxes: cap their size so that n of them fill at most the config's share of the ground
        # (random placement jams otherwise). Leaves the paper's worlds (n <= 10) unchanged.
        s_max = min(s_max, max(s_min, w * math.sqrt(MAX_GROUND_FILL / n)))
    h_min, h_max = world.obstacle_height_min_m, world.obstacle_height_max_m
    kept = np.zeros((0, 5))
    for round_ in range(_PLACEMENT_TRIES):
        need = n - len(kept)
        if need <= 0:
            break
        k = 2 * need + 4
        u = rng.random((k, 5))  # one draw per round: size x, size y, x, y, height
        cand = np.empty((k, 5))
        if round_ < _PLACEMENT_TRIES // 2:
            cand[:, 2:4] = s_min + (s_max - s_min) * u[:, 0:2]
        else:
            cand[:, 2:4] = s_min
        cand[:, 0:2] = (w - cand[:, 2:4]) * u[:, 2:4]
        cand[:, 4] = h_min + (h_max - h_min) * u[:, 4]
        foot = np.concatenate([cand[:, 0:2], cand[:, 0:2] + cand[:, 2:4]], axis=1)
        ok = ~(_overlap(foot, foot) & _below_diagonal(k)).any(axis=1)
        if len(kept):
            kept_foot = np.concatenate([kept[:, 0:2], kept[:, 0:2] + kept[:, 2:4]], axis=1)
            ok &= ~_overlap(foot, kept_foot).any(axis=1)
        kept = np.concatenate([kept, cand[ok][:need]])
    if len(kept) < n:
        raise RuntimeError(
            f"could not place {n} obstacles without overlap; lower world.n_obstacles or world.obstacle_size_min_m"
        )
    return kept


_CANDIDATES = 16


def _free_points(rng: np.random.Generator, world: WorldConfig, cols: np.ndarray) -> np.ndarray:
    """Target, charging station and start: uniform points of the airspace outside every box.

    One draw gives 16 candidates for each; the first free one is taken. The
    start must also lie beyond the goal radius of the target.
    """
    lo = np.array([0.0, 0.0, world.h_min_m])
    span = np.array([world.size_m, world.size_m, world.h_max_m - world.h_min_m])
    chosen = np.empty((3, 3))
    for _ in range(1000):
        p = lo + span * rng.random((3 * _CANDIDATES, 3))
        free = ~points_in_boxes(p, cols).any(axis=0).reshape(3, _CANDIDATES)
        first = free.argmax(axis=1)
        if not free[[0, 1], first[:2]].all():
            continue
        chosen[:2] = p.reshape(3, _CANDIDATES, 3)[[0, 1], first[:2]]
        starts = p[2 * _CANDIDATES :]
        off = starts - chosen[0]
        # np.linalg.norm(off, axis=1)'s arithmetic, without its Python overhead.
        ok = free[2] & (np.sqrt(np.add.reduce(off * off, axis=1)) > world.goal_radius_m)
        if ok.any():
            chosen[2] = starts[ok.argmax()]
            return chosen
    raise RuntimeError("could not place points outside the obstacles; the world is too full")


def sample_scenario(rng: np.random.Generator, world: WorldConfig, n_obstacles: int | None = None) -> Scenario:
    """Draw obstacles, then target, charging station and start outside all of them.

    The start is more than one goal radius from the target, so no episode is
    won before it begins. The initial battery is left to the simulator (None).
    """
    obstacles = sample_obstacles(rng, world, world.n_obstacles if n_obstacles is None else n_obstacles)
    target, cs, start = _free_points(rng, world, columns(to_boxes(obstacles)[None]))
    return Scenario(obstacles=obstacles, start=start, target=target, charging_station=cs)


def _numbers(value: Any) -> np.ndarray:
    """``value`` as floats, refusing what only converts to a number (strings, booleans): TypeError."""
    if isinstance(value, (list, tuple)) and any(isinstance(x, (bool, np.bool_)) for x in value):
        raise TypeError(f"not numbers: {value!r}")
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise TypeError(f"not numbers: {value!r}")
    return raw.astype(float)


def _point(name: str, value: Any, world: WorldConfig) -> np.ndarray:
    try:
        p = _numbers(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"scenario.{name}={value!r}: expected [x, y, z] in metres") from None
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"scenario.{name}={value!r}: expected [x, y, z], three finite numbers in metres")
    lo = np.array([0.0, 0.0, world.h_min_m])
    hi = np.array([world.size_m, world.size_m, world.h_max_m])
    if np.any(p < lo) or np.any(p > hi):
        raise ValueError(
            f"scenario.{name}={p.tolist()}: outside the airspace "
            f"[0, {world.size_m}] x [0, {world.size_m}] x [{world.h_min_m}, {world.h_max_m}]"
        )
    return p


def _obstacles(value: Any, world: WorldConfig) -> np.ndarray:
    if (
        isinstance(value, (str, bytes, Mapping))
        or not isinstance(value, (Sequence, np.ndarray))
        or (isinstance(value, np.ndarray) and value.ndim == 0)
    ):
        raise ValueError(f"scenario.obstacles={value!r}: expected a list of [x_min, y_min, length_x, width_y, height]")
    rows = []
    for i, row in enumerate(value):
        name = f"scenario.obstacles[{i}]"
        try:
            r = _numbers(row)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name}={row!r}: expected [x_min, y_min, length_x, width_y, height]") from None
        if r.shape != (5,) or not np.all(np.isfinite(r)):
            raise ValueError(f"{name}={row!r}: expected five finite numbers [x_min, y_min, length_x, width_y, height]")
        if np.any(r[2:] <= 0):
            raise ValueError(f"{name}={r.tolist()}: length, width and height must be > 0")
        if r[0] < 0 or r[1] < 0 or r[0] + r[2] > world.size_m or r[1] + r[3] > world.size_m:
            raise ValueError(
                f"{name}={r.tolist()}: footprint must lie inside [0, {world.size_m}] x [0, {world.size_m}]"
            )
        rows.append(r)
    return np.array(rows).reshape(-1, 5)


def parse_scenario(spec: Any, world: WorldConfig) -> Scenario:
    """Validate a scenario dict and return a :class:`Scenario`; ValueError names the bad field.

    Required keys: ``start``, ``target``, ``charging_station`` ([x, y, z] metres),
    ``obstacles`` (list of [x_min, y_min, length_x, width_y, height]; may be empty),
    ``battery`` (fraction of capacity in [0, 1]).
    """
    if not isinstance(spec, Mapping):
        raise ValueError(f"scenario={spec!r}: expected a dict with keys {', '.join(SCENARIO_KEYS)}")
    for key in spec:
        if key not in SCENARIO_KEYS:
            raise ValueError(f"scenario.{key}: unknown key; valid keys are {', '.join(SCENARIO_KEYS)}")
    for key in SCENARIO_KEYS:
        if key not in spec:
            raise ValueError(f"scenario.{key}: missing; a scenario needs {', '.join(SCENARIO_KEYS)}")
    obstacles = _obstacles(spec["obstacles"], world)
    cols = columns(to_boxes(obstacles)[None])
    points = {}
    for key in ("start", "target", "charging_station"):
        p = _point(key, spec[key], world)
        inside = np.flatnonzero(points_in_boxes(p[None], cols)[:, 0])
        if inside.size:
            raise ValueError(f"scenario.{key}={p.tolist()}: inside obstacle {int(inside[0])}")
        points[key] = p
    battery = spec["battery"]
    if isinstance(battery, bool) or not isinstance(battery, (int, float, np.integer, np.floating)):
        raise ValueError(f"scenario.battery={battery!r}: expected a fraction of capacity in [0, 1]")
    try:
        fraction = float(battery)
    except OverflowError:
        fraction = math.inf
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"scenario.battery={battery!r}: must be a fraction of capacity in [0, 1]")
    return Scenario(obstacles=obstacles, battery=fraction, **points)
