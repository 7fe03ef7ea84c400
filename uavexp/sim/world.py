"""World sampling and explicit scenarios.

A :class:`Scenario` is one world: obstacles (and their velocities), start,
target, charging stations, initial battery and wind. :func:`sample_scenario` draws one from a world config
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
from uavexp.sim.wind import Gusts, parse_gusts, sample_gusts, sample_wind

#: The keys every scenario has (``charging_station`` or, in its place, ``charging_stations``).
SCENARIO_KEYS = ("start", "target", "charging_station", "obstacles", "battery")
#: The keys a scenario may add: a wind, the boxes' velocities, several stations in place of one, gusts.
OPTIONAL_SCENARIO_KEYS = ("charging_stations", "wind", "obstacle_velocities", "wind_gusts")
ALL_SCENARIO_KEYS = SCENARIO_KEYS + OPTIONAL_SCENARIO_KEYS
_PLACEMENT_TRIES = 200


@dataclass(frozen=True)
class Scenario:
    """One world. ``obstacles`` rows are ``[x_min, y_min, length_x, width_y, height]``.

    ``charging_stations`` is (K, 3), one row per station. ``battery`` is the
    initial charge as a fraction of capacity; None means "draw it uniformly
    from [b_min, b]" (Sec. IV). ``wind`` is the episode's wind [wx, wy, wz] in
    m/s, ``obstacle_velocities`` (N, 2) the boxes' horizontal velocities in
    m/s and ``wind_gusts`` the gusts on the wind (:mod:`uavexp.sim.wind`); None
    means none.
    """

    obstacles: np.ndarray
    start: np.ndarray
    target: np.ndarray
    charging_stations: np.ndarray
    battery: float | None = None
    wind: np.ndarray | None = None
    obstacle_velocities: np.ndarray | None = None
    wind_gusts: Gusts | None = None

    def __post_init__(self) -> None:
        # One station may be given as its point [x, y, z].
        stations = self.charging_stations
        if not (isinstance(stations, np.ndarray) and stations.ndim == 2):
            object.__setattr__(self, "charging_stations", np.atleast_2d(np.asarray(stations, dtype=float)))

    @property
    def boxes(self) -> np.ndarray:
        return to_boxes(self.obstacles)

    @property
    def charging_station(self) -> np.ndarray:
        """The first charging station (the only one in the paper's worlds)."""
        return self.charging_stations[0]

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the plain dict :func:`parse_scenario` takes back (``reset(options={"scenario": ...})``).

        One station is written as ``charging_station``, several as ``charging_stations``; ``wind``,
        ``obstacle_velocities`` and ``wind_gusts`` only where there are any. ``battery`` None (drawn at reset)
        stays None, which :func:`parse_scenario` refuses: record the drawn battery first (the env's
        ``scenario`` does).
        """
        spec: dict[str, Any] = {
            "start": self.start.tolist(),
            "target": self.target.tolist(),
            "obstacles": self.obstacles.tolist(),
            "battery": self.battery,
        }
        if len(self.charging_stations) == 1:
            spec["charging_station"] = self.charging_stations[0].tolist()
        else:
            spec["charging_stations"] = self.charging_stations.tolist()
        if self.wind is not None and np.any(self.wind != 0):
            spec["wind"] = self.wind.tolist()
        if self.obstacle_velocities is not None and np.any(self.obstacle_velocities != 0):
            spec["obstacle_velocities"] = self.obstacle_velocities.tolist()
        if self.wind_gusts is not None:
            spec["wind_gusts"] = self.wind_gusts.to_dict()
        return spec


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
    """Target, the K charging stations and start: uniform points of the airspace outside every box, (K + 2, 3).

    One draw gives 16 candidates for each; the first free one is taken. The
    start must also lie beyond the goal radius of the target.
    """
    lo = np.array([0.0, 0.0, world.h_min_m])
    span = np.array([world.size_m, world.size_m, world.h_max_m - world.h_min_m])
    k = world.n_charging_stations + 2
    fixed = np.arange(k - 1)
    chosen = np.empty((k, 3))
    for _ in range(1000):
        p = lo + span * rng.random((k * _CANDIDATES, 3))
        free = ~points_in_boxes(p, cols).any(axis=0).reshape(k, _CANDIDATES)
        first = free.argmax(axis=1)
        if not free[fixed, first[:-1]].all():
            continue
        chosen[:-1] = p.reshape(k, _CANDIDATES, 3)[fixed, first[:-1]]
        starts = p[(k - 1) * _CANDIDATES :]
        off = starts - chosen[0]
        # np.linalg.norm(off, axis=1)'s arithmetic, without its Python overhead.
        ok = free[-1] & (np.sqrt(np.add.reduce(off * off, axis=1)) > world.goal_radius_m)
        if ok.any():
            chosen[-1] = starts[ok.argmax()]
            return chosen
    raise RuntimeError("could not place points outside the obstacles; the world is too full")


def _streets(rng: np.random.Generator, world: WorldConfig) -> np.ndarray:
    """The block intervals ``[lo, hi]`` along one axis: a street, a block, a street, ... inside the map."""
    size, block = world.size_m, world.block_size_m
    lo, hi = world.street_min_m, world.street_max_m
    # Enough street widths for the most blocks that fit; one draw per axis.
    widths = lo + (hi - lo) * rng.random(int(size // (block + lo)) + 1)
    edges = []
    at = widths[0]
    for w in widths[1:]:
        if at + block + lo > size:
            break
        edges.append((at, at + block))
        at += block + w
    return np.array(edges).reshape(-1, 2)


def sample_grid_city(rng: np.random.Generator, world: WorldConfig, n: int) -> np.ndarray:
    """A Manhattan grid's buildings as obstacle rows: one square block each, on ``n`` of the grid's blocks.

    Streets between the blocks are uniform in [``street_min_m``, ``street_max_m``] (one width per street), the
    first street starts at the map's edge. The buildings stand on ``min(n, blocks)`` blocks chosen at random;
    their heights are uniform in the config's height range, except a share ``tall_share`` (rounded) that are
    taller than the airspace, so that nothing flies over them.
    """
    xs, ys = _streets(rng, world), _streets(rng, world)
    cells = np.array([(x0, y0) for x0, _ in xs for y0, _ in ys]).reshape(-1, 2)
    n = min(n, len(cells))
    built = cells[rng.permutation(len(cells))[:n]]
    h_min, h_max = world.obstacle_height_min_m, world.obstacle_height_max_m
    heights = h_min + (h_max - h_min) * rng.random(n)
    tall = rng.permutation(n)[: round(world.tall_share * n)]
    heights[tall] = world.h_max_m + world.stride_m
    side = np.full(n, world.block_size_m)
    return np.column_stack([built, side, side, heights])


def sample_velocities(rng: np.random.Generator, world: WorldConfig, n: int) -> np.ndarray | None:
    """Horizontal velocities (n, 2) of the boxes: a share ``moving_share`` (rounded) of them move, at speeds
    uniform in the config's range and uniform directions; the others stand still. None when none moves."""
    moving = round(world.moving_share * n)
    if moving == 0:
        return None
    u = rng.random((3, n))
    speed = world.obstacle_speed_min_mps + (world.obstacle_speed_max_mps - world.obstacle_speed_min_mps) * u[0]
    angle = 2.0 * np.pi * u[1]
    vel = np.column_stack([speed * np.cos(angle), speed * np.sin(angle)])
    vel[np.argsort(u[2])[moving:]] = 0.0
    return vel


def sample_scenario(rng: np.random.Generator, world: WorldConfig, n_obstacles: int | None = None) -> Scenario:
    """Draw obstacles, then target, charging stations and start outside all of them, then the boxes'
    velocities, the wind and its gusts (each only where the world has them, so the paper's worlds draw what
    they drew).

    The start is more than one goal radius from the target, so no episode is
    won before it begins. The initial battery is left to the simulator (None).
    """
    n = world.n_obstacles if n_obstacles is None else n_obstacles
    obstacles = sample_grid_city(rng, world, n) if world.layout == "grid" else sample_obstacles(rng, world, n)
    points = _free_points(rng, world, columns(to_boxes(obstacles)[None]))
    return Scenario(
        obstacles=obstacles,
        start=points[-1],
        target=points[0],
        charging_stations=points[1:-1],
        obstacle_velocities=sample_velocities(rng, world, len(obstacles)),
        wind=sample_wind(rng, world),
        wind_gusts=sample_gusts(rng, world),
    )


def _numbers(value: Any) -> np.ndarray:
    """``value`` as floats, refusing what only converts to a number (strings, booleans): TypeError."""
    if isinstance(value, (list, tuple)) and any(isinstance(x, (bool, np.bool_)) for x in value):
        raise TypeError(f"not numbers: {value!r}")
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":
        raise TypeError(f"not numbers: {value!r}")
    return raw.astype(float)


def _vector3(name: str, value: Any, what: str, unit: str) -> np.ndarray:
    """Three finite numbers, e.g. ``what="[x, y, z]"`` in ``unit``; ValueError naming ``scenario.<name>``."""
    try:
        v = _numbers(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"scenario.{name}={value!r}: expected {what} in {unit}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"scenario.{name}={value!r}: expected {what}, three finite numbers in {unit}")
    return v


def _point(name: str, value: Any, world: WorldConfig) -> np.ndarray:
    p = _vector3(name, value, "[x, y, z]", "metres")
    lo = np.array([0.0, 0.0, world.h_min_m])
    hi = np.array([world.size_m, world.size_m, world.h_max_m])
    if np.any(p < lo) or np.any(p > hi):
        raise ValueError(
            f"scenario.{name}={p.tolist()}: outside the airspace "
            f"[0, {world.size_m}] x [0, {world.size_m}] x [{world.h_min_m}, {world.h_max_m}]"
        )
    return p


def _obstacles(value: Any, world: WorldConfig) -> np.ndarray:
    rows = _rows("obstacles", value, 5, "[x_min, y_min, length_x, width_y, height]")
    for i, r in enumerate(rows):
        name = f"scenario.obstacles[{i}]"
        if np.any(r[2:] <= 0):
            raise ValueError(f"{name}={r.tolist()}: length, width and height must be > 0")
        if r[0] < 0 or r[1] < 0 or r[0] + r[2] > world.size_m or r[1] + r[3] > world.size_m:
            raise ValueError(
                f"{name}={r.tolist()}: footprint must lie inside [0, {world.size_m}] x [0, {world.size_m}]"
            )
    return rows


def _rows(name: str, value: Any, width: int, what: str) -> np.ndarray:
    """A list of rows of ``width`` finite numbers, (K, width); ValueError naming ``scenario.<name>``."""
    if (
        isinstance(value, (str, bytes, Mapping))
        or not isinstance(value, (Sequence, np.ndarray))
        or (isinstance(value, np.ndarray) and value.ndim == 0)
    ):
        raise ValueError(f"scenario.{name}={value!r}: expected a list of {what}")
    rows = []
    for i, row in enumerate(value):
        try:
            r = _numbers(row)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"scenario.{name}[{i}]={row!r}: expected {what}") from None
        if r.shape != (width,) or not np.all(np.isfinite(r)):
            raise ValueError(f"scenario.{name}[{i}]={row!r}: expected {what}, {width} finite numbers")
        rows.append(r)
    return np.array(rows).reshape(-1, width)


def parse_scenario(spec: Any, world: WorldConfig) -> Scenario:
    """Validate a scenario dict and return a :class:`Scenario`; ValueError names the bad field.

    Required keys: ``start``, ``target``, ``charging_station`` ([x, y, z] metres),
    ``obstacles`` (list of [x_min, y_min, length_x, width_y, height]; may be empty),
    ``battery`` (fraction of capacity in [0, 1]). Optional: ``charging_stations``
    ([[x, y, z], ...], at least one, in place of ``charging_station``: exactly one
    of the two), ``wind`` ([wx, wy, wz] m/s), ``obstacle_velocities`` ([[vx, vy],
    ...] m/s, one row per obstacle), ``wind_gusts`` ({"std_mps", "time_s", "seed"},
    :func:`uavexp.sim.wind.parse_gusts`).
    """
    if not isinstance(spec, Mapping):
        raise ValueError(f"scenario={spec!r}: expected a dict with keys {', '.join(SCENARIO_KEYS)}")
    for key in spec:
        if key not in ALL_SCENARIO_KEYS:
            raise ValueError(f"scenario.{key}: unknown key; valid keys are {', '.join(ALL_SCENARIO_KEYS)}")
    if "charging_station" in spec and "charging_stations" in spec:
        raise ValueError("scenario.charging_stations: give charging_station or charging_stations, not both")
    for key in SCENARIO_KEYS:
        if key not in spec and not (key == "charging_station" and "charging_stations" in spec):
            raise ValueError(f"scenario.{key}: missing; a scenario needs {', '.join(SCENARIO_KEYS)}")
    obstacles = _obstacles(spec["obstacles"], world)
    cols = columns(to_boxes(obstacles)[None])

    def free_point(key: str, value: Any) -> np.ndarray:
        p = _point(key, value, world)
        inside = np.flatnonzero(points_in_boxes(p[None], cols)[:, 0])
        if inside.size:
            raise ValueError(f"scenario.{key}={p.tolist()}: inside obstacle {int(inside[0])}")
        return p

    points = {key: free_point(key, spec[key]) for key in ("start", "target")}
    if "charging_stations" in spec:
        raw = _rows("charging_stations", spec["charging_stations"], 3, "[x, y, z] in metres")
        if not len(raw):
            raise ValueError("scenario.charging_stations=[]: expected at least one station")
        stations = np.array([free_point(f"charging_stations[{i}]", r) for i, r in enumerate(raw)])
    else:
        stations = free_point("charging_station", spec["charging_station"])[None]
    velocities = None
    if spec.get("obstacle_velocities") is not None:
        velocities = _rows("obstacle_velocities", spec["obstacle_velocities"], 2, "[vx, vy] in m/s")
        if len(velocities) != len(obstacles):
            raise ValueError(
                f"scenario.obstacle_velocities: {len(velocities)} rows for {len(obstacles)} obstacles; "
                "expected one [vx, vy] per obstacle"
            )
    wind = None if spec.get("wind") is None else _vector3("wind", spec["wind"], "[wx, wy, wz]", "m/s")
    gusts = None if spec.get("wind_gusts") is None else parse_gusts(spec["wind_gusts"])
    battery = spec["battery"]
    if isinstance(battery, bool) or not isinstance(battery, (int, float, np.integer, np.floating)):
        raise ValueError(f"scenario.battery={battery!r}: expected a fraction of capacity in [0, 1]")
    try:
        fraction = float(battery)
    except OverflowError:
        fraction = math.inf
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"scenario.battery={battery!r}: must be a fraction of capacity in [0, 1]")
    return Scenario(
        obstacles=obstacles,
        battery=fraction,
        charging_stations=stations,
        wind=wind,
        obstacle_velocities=velocities,
        wind_gusts=gusts,
        **points,
    )
