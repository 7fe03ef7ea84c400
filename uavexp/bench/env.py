"""``uavexp-bench env``: env steps/s with random actions, side by side at each obstacle count.

Measures a single Gymnasium env, Gymnasium's sync vector env of ``--num-envs`` single envs and the batched
vector env (``vector_entry_point``) of the same size, each the best of ``--repeats`` timings of roughly
``--seconds``::

    uavexp-bench env --obstacles 0 5 10 --num-envs 64 --seconds 1 --repeats 3 [--recipe [overrides]]
    uavexp-bench env --worlds urban5 grid_city dense30 dynamic windy multi_cs   # a row per world family
    uavexp-bench env --cpu-time      # CPU time, not wall time: for a machine busy with other work
    uavexp-bench env --observations lookahead guided --obstacles 10   # batched, per observation, side by side
    uavexp-bench env --record        # and write the target's measurement into BENCHMARKS.md's Targets table
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from uavexp.bench.recipe import env_config, env_label, recipe_or_exit
from uavexp.bench.tables import machine, markdown_table
from uavexp.envs import ENV_ID

#: The clock of every timing: wall time, or with ``--cpu-time`` the process's CPU time (on a machine shared
#: with other work, CPU time leaves out the waits for a core; numpy here runs on one thread).
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}
_clock = CLOCKS["wall"]


def _rate(step: Callable[[int], None], n_calls: int, env_steps_per_call: int, repeats: int) -> float:
    """Best of ``repeats`` timings of ``n_calls`` calls, in env steps per second."""
    best = float("inf")
    for _ in range(repeats):
        t0 = _clock()
        for k in range(n_calls):
            step(k)
        best = min(best, _clock() - t0)
    return n_calls * env_steps_per_call / best


def bench_single(n_obstacles: int, steps: int, repeats: int, seed: int = 0, config: Any = None) -> float:
    """Env steps/s of one single env with random actions, reset at the end of each episode."""
    env = gym.make(ENV_ID, n_obstacles=n_obstacles, **({} if config is None else {"config": config}))
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 7, steps)

    def step(k: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[k])
        if terminated or truncated:
            env.reset()

    return _rate(step, steps, 1, repeats)


def bench_vector(
    n_obstacles: int, num_envs: int, steps: int, repeats: int, mode: str, seed: int = 0, config: Any = None
) -> float:
    """Env steps/s of a Gymnasium vector env of ``num_envs`` (``mode``: ``gym.make_vec``'s vectorization mode)."""
    kwargs = {} if config is None else {"config": config}
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=mode, n_obstacles=n_obstacles, **kwargs)
    envs.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 7, (steps, num_envs))

    def step(k: int) -> None:
        envs.step(actions[k])

    rate = _rate(step, steps, num_envs, repeats)
    envs.close()
    return rate


def batched_rate(n_obstacles: int, num_envs: int, seconds: float, repeats: int, config: Any = None) -> float:
    """Env steps/s of the batched vector env, each timing sized to roughly ``seconds`` from a short probe."""
    probe = bench_vector(n_obstacles, num_envs, 20, 1, "vector_entry_point", config=config)
    calls = max(20, int(probe * seconds / num_envs))
    return bench_vector(n_obstacles, num_envs, calls, repeats, "vector_entry_point", config=config)


def bench_env(
    obstacles: Sequence[int], num_envs: int, seconds: float, repeats: int, config: Any = None
) -> list[dict[str, float]]:
    """Env steps/s with random actions: single env, Gymnasium sync vector env, batched vector env.

    ``config``: a SimConfig for every env (default: the env's defaults), its obstacle count replaced.
    """
    rows = []
    for n in obstacles:
        # Size each measurement to roughly ``seconds`` from a short probe.
        probe_single = bench_single(n, 200, 1, config=config)
        single = bench_single(n, max(200, int(probe_single * seconds)), repeats, config=config)
        sync_calls = max(5, int(single * seconds / num_envs))
        sync = bench_vector(n, num_envs, sync_calls, repeats, "sync", config=config)
        batched = batched_rate(n, num_envs, seconds, repeats, config=config)
        rows.append({"obstacles": n, "single": single, "sync": sync, "batched": batched})
    return rows


def bench_worlds(
    worlds: Sequence[str], num_envs: int, seconds: float, repeats: int, config: Any = None
) -> list[dict[str, Any]]:
    """:func:`bench_env` of each world family (``conf/world/<name>.yaml`` over ``config``'s world), a row each."""
    from uavexp.sim.config import make_config
    from uavexp.sim.presets import load

    base = make_config(config)
    rows: list[dict[str, Any]] = []
    for name in worlds:
        cfg = dataclasses.replace(base, world=dataclasses.replace(base.world, **load("world", name)))
        row: dict[str, Any] = bench_env([cfg.world.n_obstacles], num_envs, seconds, repeats, cfg)[0]
        rows.append({"world": name, **row})
    return rows


def bench_observations(
    obstacles: Sequence[int], observations: Sequence[str], num_envs: int, seconds: float, repeats: int, config: Any
) -> list[dict[str, Any]]:
    """Batched env steps/s per observation (the world's ``observation``) at each obstacle count: the
    observations take turns within each repeat, so that a change in the machine's load falls on all alike."""
    from uavexp.sim.config import make_config

    base = make_config(config)
    configs = {o: dataclasses.replace(base, world=dataclasses.replace(base.world, observation=o)) for o in observations}
    rows = []
    for n in obstacles:
        rates = {o: batched_rate(n, num_envs, seconds, 1, c) for o, c in configs.items()}
        for _ in range(repeats - 1):
            for o, c in configs.items():
                rates[o] = max(rates[o], batched_rate(n, num_envs, seconds, 1, c))
        rows.append({"obstacles": n, **rates})
    return rows


def format_observation_table(rows: list[dict[str, Any]], num_envs: int) -> str:
    """A row per obstacle count: each observation's batched steps/s and its share of the first's."""
    names = [k for k in rows[0] if k != "obstacles"]
    header = ["obstacles", *(f"{o} x{num_envs} (steps/s)" for o in names), *(f"{o} / {names[0]}" for o in names[1:])]
    cells = [
        [str(r["obstacles"]), *(f"{r[o]:,.0f}" for o in names), *(f"{r[o] / r[names[0]]:.0%}" for o in names[1:])]
        for r in rows
    ]
    return markdown_table(header, cells)


def format_env_table(rows: list[dict[str, Any]], num_envs: int) -> str:
    """The env table: a row per obstacle count (or world family), the three rates and the batched / sync ratio."""
    family = bool(rows) and "world" in rows[0]
    lines = [
        ("| world " if family else "") + f"| obstacles | single env (steps/s) | sync vector x{num_envs} (steps/s) "
        f"| batched x{num_envs} (steps/s) | batched / sync |",
        ("|---" if family else "") + "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            (f"| {r['world']} " if family else "")
            + f"| {r['obstacles']} | {r['single']:,.0f} | {r['sync']:,.0f} | {r['batched']:,.0f} "
            f"| {r['batched'] / r['sync']:.1f}x |"
        )
    return "\n".join(lines)


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench env``: checks the arguments, measures and prints the env table."""
    global _clock
    _clock = CLOCKS["cpu" if args.cpu_time else "wall"]
    if args.num_envs < 1 or args.seconds <= 0 or args.repeats < 1 or min(args.obstacles) < 0:
        parser.error("--num-envs and --repeats must be >= 1, --seconds > 0, --obstacles >= 0")
    if args.overrides:
        if not args.recipe:
            parser.error(f"{' '.join(args.overrides)}: recipe overrides need --recipe")
        recipe_or_exit(parser, args.overrides)  # a bad override: one line, exit 2
    from uavexp.bench import targets

    clock = "CPU time" if args.cpu_time else "wall time"
    head = f"# uavexp-bench env ({machine()}; {env_label(args)}; random actions; best of {args.repeats}, {clock})"
    defaults = args.num_envs == 64 and 10 in args.obstacles and not args.recipe and not args.worlds
    if args.observations:
        from uavexp.sim.config import OBSERVATIONS

        unknown = [o for o in args.observations if o not in OBSERVATIONS]
        if unknown:
            parser.error(f"--observations {' '.join(unknown)}: valid are {', '.join(OBSERVATIONS)}")
        if args.record and not (defaults and args.observations[:2] == ["lookahead", "guided"]):
            parser.error(
                "--record with --observations measures the target's case: --observations lookahead guided, "
                "--obstacles including 10, --num-envs 64, no --recipe"
            )
        obs_rows = bench_observations(
            args.obstacles, args.observations, args.num_envs, args.seconds, args.repeats, env_config(args)
        )
        print(head)
        print(format_observation_table(obs_rows, args.num_envs))
        at_10 = next(r for r in obs_rows if r["obstacles"] == 10) if args.record else None
        if at_10 is not None:
            targets.report(args.targets_file, {"guided_env": at_10["guided"] / at_10["lookahead"]})
        return
    if args.record and not defaults:
        parser.error(
            "--record measures the target's case: --obstacles including 10, --num-envs 64, no --recipe, no --worlds"
        )
    if args.worlds:
        from uavexp.sim.presets import names

        unknown = [w for w in args.worlds if w not in names("world")]
        if unknown:
            parser.error(f"--worlds {' '.join(unknown)}: valid worlds are {', '.join(names('world'))}")
        rows: list[dict[str, Any]] = bench_worlds(
            args.worlds, args.num_envs, args.seconds, args.repeats, env_config(args)
        )
    else:
        rows = bench_env(args.obstacles, args.num_envs, args.seconds, args.repeats, env_config(args))
    print(head)
    print(format_env_table(rows, args.num_envs))
    if args.record:
        at_10 = next(r for r in rows if r["obstacles"] == 10)
        targets.report(args.targets_file, {"batched_env": at_10["batched"] / at_10["sync"]})
