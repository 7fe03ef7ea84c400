"""Episodes flown again, traced step by step, for the trajectory figures and the replays.

A flight is the episode of its seed flown alone (the same world and actions as in the batched evaluation,
:func:`uavexp.experiment.evaluate.run_episodes`); :class:`uavexp.report.figures.Flight` holds its trace, and
:mod:`uavexp.report.figures` and :mod:`uavexp.report.replays` draw it.

Example:
    >>> from uavexp.agents import ClimbCruisePolicy
    >>> from uavexp.sim import make_config
    >>> cfg = make_config(n_obstacles=0)
    >>> f = fly(ClimbCruisePolicy(cfg), cfg, n_obstacles=0, seed=1000000)
    >>> f.path.shape[1], f.steps == len(f.battery) - 1, f.outcome in ("success", "collision", "low_battery", "stuck")
    (3, True, True)
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from gymnasium.utils import seeding

from uavexp.experiment.evaluate import Acting
from uavexp.report.figures import Flight
from uavexp.report.replays import select_episodes, write_replay
from uavexp.runtime import fork_map
from uavexp.sim.config import SimConfig
from uavexp.sim.core import HOVER, OUTCOMES, BatchSim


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
    """Fly episodes ``(n_obstacles, seed)`` again, one batch of worlds per obstacle count, tracing each; the
    flights in the order of ``episodes``.

    Each world evolves as it would alone (its own generator; the actor's action of a world depends on its
    observation only), as in the batched evaluation; a batch costs little more than its longest episode.
    """
    from uavexp.agents.learned import deterministic_actor, torch_threads

    actor = deterministic_actor(policy) if deterministic else None
    flights: dict[int, Flight] = {}
    with torch_threads(1) if actor is not None else contextlib.nullcontext():
        for n in sorted({n for n, _ in episodes}):
            idx = [k for k, (m, _) in enumerate(episodes) if m == n]
            for k, f in zip(idx, _fly(policy, actor, config, n, [episodes[k][1] for k in idx], deterministic)):
                flights[k] = f
    return [flights[k] for k in range(len(episodes))]


def _fly(
    policy: Any, actor: Any, config: SimConfig, n_obstacles: int, seeds: Sequence[int], deterministic: bool
) -> list[Flight]:
    cfg = dataclasses.replace(
        config,
        world=dataclasses.replace(config.world, n_obstacles=n_obstacles),
        reward=dataclasses.replace(config.reward, goal_distance="euclidean"),  # rewards do not change the flight
    )
    b = len(seeds)
    sim = BatchSim(cfg, b)
    rows = list(range(b))
    obs = sim.reset_worlds(rows, rngs=[seeding.np_random(int(s))[0] for s in seeds])
    if getattr(policy, "needs_world", False):
        policy.start(sim, rows)
    acting = Acting(policy, b)
    path, battery, task = [sim.pos.copy()], [sim.battery_j.copy()], [sim.task_target.copy()]
    active = np.ones(b, dtype=bool)
    ends: dict[int, tuple[BatchSim, int, str]] = {}
    while active.any():
        if actor is not None:
            actions = np.full(b, HOVER, dtype=np.int64)
            actions[active] = actor(obs[active])
        else:
            actions = np.where(active, acting(obs, sim, deterministic).reshape(b), HOVER)
        res = sim.step(actions)
        obs = res.obs
        path.append(sim.pos.copy())
        battery.append(sim.battery_j.copy())
        task.append(sim.task_target.copy())
        for i in map(int, np.flatnonzero((res.terminated | res.truncated) & active)):
            alone = copy.deepcopy(sim)  # world i in its final state, alone, for the drawings
            alone.keep_worlds([i])
            ends[i] = (alone, len(path), str(OUTCOMES[int(res.outcome[i])]))
            active[i] = False
    flights = []
    for i, seed in enumerate(seeds):
        alone, t, outcome = ends[i]
        flights.append(
            Flight(
                alone,
                n_obstacles,
                int(seed),
                np.array([p[i] for p in path[:t]]),
                np.array([e[i] for e in battery[:t]]) / sim.energy.capacity_j,
                np.array([bool(x[i]) for x in task[:t]]),
                outcome,
            )
        )
    return flights


def render_replays(
    policy: Any,
    config: SimConfig,
    records: pd.DataFrame,
    k: int,
    out_dir: Path,
    deterministic: bool = True,
    workers: int = 1,
) -> list[Path]:
    """Fly the episodes :func:`select_episodes` picks (one batch, :func:`uavexp.experiment.flights.fly_many`) and render
    them on ``workers`` processes (:func:`uavexp.runtime.fork_map`); the files written (GIF and PNG for each,
    in the order of the picks)."""
    picks = select_episodes(records, k)
    episodes = [(int(r.obstacles), int(r.episode_seed)) for r in picks.itertuples()]
    flights = fly_many(policy, config, episodes, deterministic) if episodes else []
    return [path for files in fork_map(lambda f: write_replay(f, out_dir), flights, workers) for path in files]
