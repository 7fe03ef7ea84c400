"""Batched evaluation: episodes -> one record each (the rates and tables of records: :mod:`uavexp.report.tables`).

Episode k of an obstacle count is the world a single env builds with
``reset(seed=seed + k)``, so results do not depend on how episodes are
batched. Worlds run ``batch_size`` at a time; a finished slot takes the next
episode.

Example:
    >>> from uavexp.agents import ClimbCruisePolicy
    >>> from uavexp.sim import make_config
    >>> cfg = make_config(n_obstacles=0)
    >>> df = run_episodes(ClimbCruisePolicy(cfg), cfg, n_obstacles=0, seeds=range(20))
    >>> len(df), sorted(set(df["outcome"]))
    (20, ['success'])
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import inspect
import sys
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeGuard

import numpy as np
import pandas as pd
from gymnasium.utils import seeding

from uavexp.report.flight import Flight
from uavexp.sim.config import SimConfig
from uavexp.sim.core import HOVER, OUTCOMES, BatchSim

if TYPE_CHECKING:
    from uavexp.agents.portable import PolicyRef
    from uavexp.runtime import Workers


class Policy(Protocol):
    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, Any]: ...


class _WorldPolicy(Policy, Protocol):
    """A policy that plans from the world, not only the observations (the oracle): its ``needs_world`` is
    true, and :func:`run_episodes` calls its ``start`` with the simulator and the slots that began an episode."""

    def start(self, sim: BatchSim, slots: Any) -> None: ...


def _needs_world(policy: Policy) -> TypeGuard[_WorldPolicy]:
    return getattr(policy, "needs_world", False)


class Acting:
    """A policy's ``predict`` over a batch of worlds, step after step: it carries a recurrent policy's state
    (RecurrentPPO's LSTM) with the episode starts, and gives a masked policy (MaskablePPO) the action masks
    of :meth:`BatchSim.action_masks`. Other policies get the same call and ignore both.

    :param policy: anything with SB3's ``predict``.
    :param b: the batch size (worlds).
    """

    def __init__(self, policy: Policy, b: int) -> None:
        self.policy = policy
        self.state: Any = None
        self.starts = np.ones(b, dtype=bool)
        try:
            self.masked = "action_masks" in inspect.signature(policy.predict).parameters
        except (TypeError, ValueError):
            self.masked = False

    def started(self, slots: Any) -> None:
        """Worlds ``slots`` began an episode: a recurrent policy starts them from a fresh state."""
        self.starts[np.asarray(slots, dtype=np.int64)] = True

    def __call__(self, obs: np.ndarray, sim: BatchSim, deterministic: bool) -> np.ndarray:
        """The actions (B,) for the observations of ``sim``'s worlds."""
        kwargs: dict[str, Any] = {"action_masks": sim.action_masks()} if self.masked else {}
        actions, self.state = self.policy.predict(
            obs, state=self.state, episode_start=self.starts, deterministic=deterministic, **kwargs
        )
        self.starts = np.zeros_like(self.starts)
        return np.asarray(actions)


def run_episodes(
    policy: Policy,
    config: SimConfig,
    n_obstacles: int,
    seeds: Iterable[int],
    batch_size: int = 500,
    deterministic: bool = True,
    max_batch_steps: int | None = None,
    shortest_paths: bool = False,
) -> pd.DataFrame:
    """Run one episode per seed with ``n_obstacles`` obstacles; one record (row) per episode.

    ``shortest_paths`` adds ``shortest_path_m``, the oracle's planned path length
    (charging detour included; NaN where the episode is infeasible), for SPL.

    An SB3 actor-critic model (or a shipped policy) acting deterministically is
    run through :func:`~uavexp.agents.learned.deterministic_actor` on the slots
    still flying only: the same actions as its ``predict``, cheaper.
    """
    records, _ = _episodes(
        policy, config, n_obstacles, seeds, batch_size, deterministic, max_batch_steps, shortest_paths, trace=False
    )
    return records


def fly_episodes(
    policy: Policy, config: SimConfig, n_obstacles: int, seeds: Sequence[int], deterministic: bool = True
) -> list[Flight]:
    """The episodes of ``seeds`` flown in one batch by :func:`run_episodes`' own loop, each traced step by step
    (its positions, battery and task flag) and kept with its world in its final state; in the order of ``seeds``
    (distinct). The same episodes as the evaluation's, whatever the batch: each world evolves on its own seed.
    """
    _, flights = _episodes(policy, config, n_obstacles, seeds, len(seeds), deterministic, None, False, trace=True)
    by_seed = {f.seed: f for f in flights}
    return [by_seed[int(s)] for s in seeds]


def _episodes(
    policy: Policy,
    config: SimConfig,
    n_obstacles: int,
    seeds: Iterable[int],
    batch_size: int,
    deterministic: bool,
    max_batch_steps: int | None,
    shortest_paths: bool,
    trace: bool,
) -> tuple[pd.DataFrame, list[Flight]]:
    """The one episode loop: records of every episode and, with ``trace``, its flight."""
    from uavexp.agents.oracle import plan_episode

    seeds = [int(s) for s in seeds]
    # Rewards are not recorded: the geodesic distance fields would only cost time.
    cfg = dataclasses.replace(
        config,
        world=dataclasses.replace(config.world, n_obstacles=n_obstacles),
        reward=dataclasses.replace(config.reward, goal_distance="euclidean"),
    )
    b = max(1, min(batch_size, len(seeds)))
    sim = BatchSim(cfg, num_worlds=b)
    queue = list(reversed(seeds))
    slot_seed = np.full(b, -1, dtype=np.int64)
    start: dict[str, np.ndarray] = {k: np.zeros(b) for k in ("battery", "d_start_target", "d_start_cs", "d_cs_target")}
    records: list[dict[str, Any]] = []
    flights: list[Flight] = []
    traces: dict[int, tuple[list, list, list]] = {}  # episode seed -> positions, battery, task flags
    shortest = np.full(b, np.nan)

    def record_step(slots: Any) -> None:
        for i in slots:
            path, battery, task = traces[int(slot_seed[i])]
            path.append(sim.pos[i].copy())
            battery.append(float(sim.battery_j[i]))
            task.append(bool(sim.task_target[i]))

    def fill(slots: np.ndarray) -> np.ndarray:
        take = [int(s) for s in slots[: len(queue)]]
        if take:
            episode_seeds = [queue.pop() for _ in take]
            obs_rows = sim.reset_worlds(take, rngs=[seeding.np_random(s)[0] for s in episode_seeds])
            slot_seed[take] = episode_seeds
            if trace:
                traces.update({s: ([], [], []) for s in episode_seeds})
                record_step(take)
            start["battery"][take] = sim.battery_j[take] / sim.energy.capacity_j
            start["d_start_target"][take] = np.linalg.norm(sim.target[take] - sim.pos[take], axis=1)
            start["d_start_cs"][take] = np.linalg.norm(sim.cs[take] - sim.pos[take], axis=1)
            start["d_cs_target"][take] = np.linalg.norm(sim.target[take] - sim.cs[take], axis=1)
            if shortest_paths:
                for i in take:
                    plan = plan_episode(sim, i)
                    shortest[i] = plan.length_m(sim.world.stride_m) if plan.feasible else np.nan
            obs[take] = obs_rows
            acting.started(take)
            if _needs_world(policy):  # a planner that knows the map (the oracle)
                policy.start(sim, take)
        slot_seed[slots[len(take) :]] = -1
        return obs

    obs = np.zeros((b, sim.obs_dim), dtype=np.float32)
    acting = Acting(policy, b)
    obs = fill(np.arange(b))
    actor = None
    threads: Any = contextlib.nullcontext()
    if deterministic and "stable_baselines3" in sys.modules:  # else the policy is no SB3 model
        from uavexp.agents.learned import deterministic_actor, torch_threads

        actor = deterministic_actor(policy)
        threads = torch_threads(1) if actor is not None else threads
    limit = max_batch_steps or (len(seeds) // b + 2) * (sim.max_steps + 1)
    with threads:  # the one-thread choice of torch_threads
        for _ in range(limit):
            active = slot_seed >= 0
            if not active.any():
                break
            if actor is not None:
                actions = np.full(b, HOVER, dtype=np.int64)
                actions[active] = actor(obs[active])
            else:
                actions = np.where(active, acting(obs, sim, deterministic).reshape(b), HOVER)
            res = sim.step(actions)
            obs = res.obs
            done = np.flatnonzero((res.terminated | res.truncated) & active)
            if trace:
                record_step(np.flatnonzero(active))
            for i in done:
                if trace:
                    alone = copy.deepcopy(sim)  # world i in its final state, alone, for the drawings
                    alone.keep_worlds([int(i)])
                    path, battery, task = traces.pop(int(slot_seed[i]))
                    flights.append(
                        Flight(
                            alone,
                            n_obstacles,
                            int(slot_seed[i]),
                            np.array(path),
                            np.array(battery) / sim.energy.capacity_j,
                            np.array(task),
                            str(OUTCOMES[int(res.outcome[i])]),
                        )
                    )
                records.append(
                    {
                        "episode_seed": int(slot_seed[i]),
                        "obstacles": n_obstacles,
                        "outcome": OUTCOMES[int(res.outcome[i])],
                        "steps": int(sim.steps[i]),
                        "path_length_m": float(sim.distance_m[i]),
                        "energy_used_j": float(sim.energy_used_j[i]),
                        "charges": int(sim.charges[i]),
                        "initial_battery": float(start["battery"][i]),
                        "d_start_target_m": float(start["d_start_target"][i]),
                        "d_start_cs_m": float(start["d_start_cs"][i]),
                        "d_cs_target_m": float(start["d_cs_target"][i]),
                    }
                )
                if shortest_paths:
                    records[-1]["shortest_path_m"] = float(shortest[i])
            if done.size:
                obs = fill(done)
                if actor is not None and not queue:
                    # No episode left to start: shrink the batch to the worlds still flying (the actor's
                    # actions depend on each world's observation only, so the episodes are unchanged).
                    flying = np.flatnonzero(slot_seed >= 0)
                    if 0 < len(flying) <= b // 2:
                        sim.keep_worlds(flying)
                        b = len(flying)
                        slot_seed, obs, shortest = slot_seed[flying], obs[flying], shortest[flying]
                        start = {k: v[flying] for k, v in start.items()}
        else:
            raise RuntimeError("evaluation did not finish; an episode exceeded its step limit")
    frame = pd.DataFrame.from_records(records).sort_values("episode_seed", kind="stable").reset_index(drop=True)
    return frame, flights


def evaluate(
    policy: Policy | PolicyRef,
    config: SimConfig,
    obstacles: Sequence[int],
    episodes: int,
    seed: int,
    batch_size: int = 500,
    deterministic: bool = True,
    shortest_paths: bool = False,
    workers: int | Workers = 1,
) -> pd.DataFrame:
    """The paper's protocol: ``episodes`` episodes (seeds ``seed + k``) for each obstacle count.

    With ``workers`` > 1 processes (a number, or a :class:`uavexp.runtime.Workers` the caller holds) the
    episodes of each count are split into that many shards of consecutive seeds, spread over the processes
    (the policy sent as :func:`uavexp.agents.portable.portable` makes it): the same records, as each episode
    depends on its seed only. A policy whose actions draw random numbers (``deterministic=False``, or a
    policy with ``stochastic = True`` such as the random one) runs in this process: its draws depend on the
    batching.
    """
    from uavexp.agents.portable import PolicyRef, portable
    from uavexp.runtime import workers_of

    stochastic = not deterministic or getattr(policy, "stochastic", False)
    with workers_of(1 if stochastic else workers) as pool:
        seeds = range(seed, seed + episodes)
        size = max(1, -(-episodes // pool.n))  # ceil: at most one shard per process and count
        shards = [(n, seeds[i : i + size]) for n in obstacles for i in range(0, episodes, size)]
        if pool.n <= 1:
            here = policy.load() if isinstance(policy, PolicyRef) else policy
            frames = [_records(here, config, n, s, batch_size, deterministic, shortest_paths) for n, s in shards]
            return pd.concat(frames, ignore_index=True)
        # The processes take the shards with more obstacles (longer episodes) first, so that they finish together.
        order = sorted(range(len(shards)), key=lambda k: -shards[k][0])
        ref = portable(policy)
        run = functools.partial(_shard_records, ref, config, batch_size, deterministic, shortest_paths)
        by_shard = dict(zip(order, pool.map(run, [shards[k] for k in order])))
    return pd.concat([by_shard[k] for k in range(len(shards))], ignore_index=True)


def _records(
    policy: Policy,
    config: SimConfig,
    n_obstacles: int,
    seeds: Sequence[int],
    batch_size: int,
    deterministic: bool,
    shortest_paths: bool,
) -> pd.DataFrame:
    return run_episodes(policy, config, n_obstacles, seeds, batch_size, deterministic, shortest_paths=shortest_paths)


def _shard_records(
    policy: PolicyRef,
    config: SimConfig,
    batch_size: int,
    deterministic: bool,
    shortest_paths: bool,
    shard: tuple[int, Sequence[int]],
) -> pd.DataFrame:
    """One shard's records, in whichever process runs it (a worker builds the policy once)."""
    return _records(policy.load(), config, shard[0], shard[1], batch_size, deterministic, shortest_paths)
