"""The wind of the ``windy`` family: a steady horizontal wind per episode and, optionally, gusts on it.

A world config with ``wind_speed_max_mps`` > 0 draws a wind per episode (:func:`sample_wind`); one with
``wind_gust_std_mps`` > 0 also draws gusts (:func:`sample_gusts`): on each horizontal axis, a first-order
Gauss–Markov process (exponentially correlated noise, the discrete form of an Ornstein–Uhlenbeck process)
of standard deviation σ and correlation time τ,

    g_0 ~ N(0, σ²),    g_{t+1} = a·g_t + σ·√(1 − a²)·ε_t,    a = exp(−Δt/τ),    ε_t ~ N(0, 1),

stationary from the first step: every g_t has standard deviation σ, and neighbouring steps correlate by a.
The wind blowing during step t is the episode's wind plus [g_t, 0]; the rotors work at the airspeed in it
(:meth:`uavexp.sim.energy.EnergyModel.action_energy_j`). A scenario carries its gusts as
:class:`Gusts` (σ, τ and the seed of ε), so that it reproduces the episode exactly.

Example:
    >>> g = Gusts(std_mps=2.0, time_s=5.0, seed=7).sequence(steps=20_000, dt_s=1.0)
    >>> g.shape, bool(np.all(g[:, 2] == 0.0))
    ((20000, 3), True)
    >>> round(float(g[:, :2].std()), 1)  # σ
    2.0
    >>> round(float(np.corrcoef(g[:-1, 0], g[1:, 0])[0, 1]), 2), round(float(np.exp(-1 / 5)), 2)  # a
    (0.82, 0.82)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavexp.sim.config import WorldConfig

#: The keys of a scenario's ``wind_gusts``.
GUST_KEYS = ("std_mps", "time_s", "seed")


@dataclass(frozen=True)
class Gusts:
    """An episode's gusts: ``std_mps`` σ per horizontal axis, ``time_s`` the correlation time τ, and the
    ``seed`` of the normal draws ε."""

    std_mps: float
    time_s: float
    seed: int

    def sequence(self, steps: int, dt_s: float) -> np.ndarray:
        """The gusts of steps 0 .. ``steps`` − 1, (steps, 3) m/s (the vertical column zero)."""
        from scipy.signal import lfilter  # the recurrence as a linear filter (imported only for gusts)

        eps = np.random.default_rng(self.seed).standard_normal((steps, 2))
        a = math.exp(-dt_s / self.time_s)
        out = np.zeros((steps, 3))
        # y_t = a·y_{t−1} + σ√(1 − a²)·ε_t for t ≥ 1, started at y_0 = σ·ε_0 (the filter's initial state).
        kicks = np.vstack([np.zeros((1, 2)), eps[1:]])
        out[:, :2], _ = lfilter(
            [self.std_mps * math.sqrt(1.0 - a * a)], [1.0, -a], kicks, axis=0, zi=self.std_mps * eps[:1]
        )
        return out

    def to_dict(self) -> dict[str, Any]:
        """The gusts as a scenario's ``wind_gusts`` (what :func:`parse_gusts` takes back)."""
        return {"std_mps": self.std_mps, "time_s": self.time_s, "seed": self.seed}


def parse_gusts(value: Any) -> Gusts:
    """A scenario's ``wind_gusts`` dict as :class:`Gusts`; ValueError naming ``scenario.wind_gusts.<key>``.

    >>> parse_gusts({"std_mps": 1.5, "time_s": 4, "seed": 3})
    Gusts(std_mps=1.5, time_s=4.0, seed=3)
    >>> parse_gusts({"std_mps": -1, "time_s": 4, "seed": 3})
    Traceback (most recent call last):
    ...
    ValueError: scenario.wind_gusts.std_mps=-1: expected a finite number >= 0 (m/s)
    """
    if not isinstance(value, Mapping) or set(value) != set(GUST_KEYS):
        raise ValueError(f"scenario.wind_gusts={value!r}: expected a dict with keys {', '.join(GUST_KEYS)}")
    numbers = {}
    for key, low, what in (("std_mps", 0.0, ">= 0 (m/s)"), ("time_s", None, "> 0 (seconds)")):
        x = value[key]
        ok = not isinstance(x, bool) and isinstance(x, (int, float, np.integer, np.floating))
        if not ok or not math.isfinite(x) or (x < low if low is not None else x <= 0):
            raise ValueError(f"scenario.wind_gusts.{key}={x!r}: expected a finite number {what}")
        numbers[key] = float(x)
    seed = value["seed"]
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"scenario.wind_gusts.seed={seed!r}: expected an integer >= 0")
    return Gusts(numbers["std_mps"], numbers["time_s"], int(seed))


def sample_wind(rng: np.random.Generator, world: WorldConfig) -> np.ndarray | None:
    """The episode's horizontal wind [wx, wy, 0]: speed uniform in the config's range, direction uniform.
    None when the range is 0 to 0."""
    if world.wind_speed_max_mps == 0.0:
        return None
    u = rng.random(2)
    speed = world.wind_speed_min_mps + (world.wind_speed_max_mps - world.wind_speed_min_mps) * u[0]
    angle = 2.0 * np.pi * u[1]
    return np.array([speed * np.cos(angle), speed * np.sin(angle), 0.0])


def sample_gusts(rng: np.random.Generator, world: WorldConfig) -> Gusts | None:
    """The episode's gusts (the config's σ and τ, a seed drawn from ``rng``); None when σ is 0."""
    if world.wind_gust_std_mps == 0.0:
        return None
    return Gusts(world.wind_gust_std_mps, world.wind_gust_time_s, int(rng.integers(2**63 - 1)))
