"""Episodes flown again, traced step by step, for the trajectory figures and the replays.

A flight is the episode of its seed, flown by the evaluation's own loop
(:func:`uavexp.experiment.evaluate.fly_episodes`: the same world and actions as
:func:`~uavexp.experiment.evaluate.run_episodes` gives its record); :class:`uavexp.report.flight.Flight` holds its
trace, :mod:`uavexp.report.figures` and :mod:`uavexp.report.replays` draw it.

Example:
    >>> from uavexp.agents import ClimbCruisePolicy
    >>> from uavexp.sim import make_config
    >>> cfg = make_config(n_obstacles=0)
    >>> f = fly(ClimbCruisePolicy(cfg), cfg, n_obstacles=0, seed=1000000)
    >>> f.path.shape[1], f.steps == len(f.battery) - 1, f.outcome in ("success", "collision", "low_battery", "stuck")
    (3, True, True)
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from uavexp.experiment.evaluate import fly_episodes
from uavexp.report.flight import Flight
from uavexp.report.replays import select_episodes, write_replay
from uavexp.runtime import Workers, workers_of
from uavexp.sim.config import SimConfig


def fly(policy: Any, config: SimConfig, n_obstacles: int, seed: int, deterministic: bool = True) -> Flight:
    """Fly episode ``seed`` again in a single world (as :func:`uavexp.experiment.evaluate.run_episodes` does),
    tracing it.

    An SB3 actor-critic acting deterministically acts through :func:`~uavexp.agents.learned.deterministic_actor`,
    with one torch thread, as in the evaluation (the same actions as its ``predict``).
    """
    return fly_many(policy, config, [(n_obstacles, seed)], deterministic)[0]


def fly_many(
    policy: Any, config: SimConfig, episodes: Sequence[tuple[int, int]], deterministic: bool = True
) -> list[Flight]:
    """Fly episodes ``(n_obstacles, seed)`` again, one batch of worlds per obstacle count, tracing each
    (:func:`uavexp.experiment.evaluate.fly_episodes`, the evaluation's own loop); the flights in the order of
    ``episodes``. A batch costs little more than its longest episode.
    """
    flights: dict[tuple[int, int], Flight] = {}
    for n in sorted({n for n, _ in episodes}):
        seeds = list(dict.fromkeys(s for m, s in episodes if m == n))
        flights.update({(n, f.seed): f for f in fly_episodes(policy, config, n, seeds, deterministic)})
    return [flights[(n, int(s))] for n, s in episodes]


def render_replays(
    policy: Any,
    config: SimConfig,
    records: pd.DataFrame,
    k: int,
    out_dir: Path,
    deterministic: bool = True,
    workers: int | Workers = 1,
) -> list[Path]:
    """Fly the episodes :func:`select_episodes` picks (one batch, :func:`uavexp.experiment.flights.fly_many`) and render
    them on ``workers`` processes (:class:`uavexp.runtime.Workers`); the files written (GIF and PNG for each,
    in the order of the picks)."""
    picks = select_episodes(records, k)
    episodes = [(int(r.obstacles), int(r.episode_seed)) for r in picks.itertuples()]
    flights = fly_many(policy, config, episodes, deterministic) if episodes else []
    with workers_of(workers) as pool:
        written = pool.map(functools.partial(write_replay, out_dir=out_dir), flights)
    return [path for files in written for path in files]
