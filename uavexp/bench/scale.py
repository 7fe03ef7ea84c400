"""``uavexp-bench scale``: batched env steps/s against batch size and against obstacle count.

Two tables of the batched vector env with random actions: one row per batch size B (at ``--n-obstacles``)
and one row per obstacle count N (at ``--num-envs``), with the cost of one world step in microseconds::

    uavexp-bench scale --batch-sizes 1 4 16 64 256 1024 --obstacles 0 5 10 20 50 [--recipe]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from uavexp.bench.env import batched_rate
from uavexp.bench.recipe import env_config, env_label
from uavexp.bench.tables import machine, markdown_table
from uavexp.sim.config import MAX_GROUND_FILL, WorldConfig


def max_obstacles(world: WorldConfig | None = None) -> int:
    """The most obstacles the world's config accepts (``MAX_GROUND_FILL`` of the ground at the minimum footprint)."""
    w = world or WorldConfig()
    return int(MAX_GROUND_FILL * w.size_m**2 / w.obstacle_size_min_m**2)


def bench_scale(
    batch_sizes: Sequence[int],
    obstacles: Sequence[int],
    n_obstacles: int,
    num_envs: int,
    seconds: float,
    repeats: int,
    config: Any = None,
) -> tuple[list[dict[str, float]], list[dict[str, float]]]:
    """Batched env steps/s against batch size (at ``n_obstacles``) and against obstacle count (at ``num_envs``)."""
    by_batch = [
        {"batch": b, "steps_per_s": batched_rate(n_obstacles, b, seconds, repeats, config)} for b in batch_sizes
    ]
    by_obstacles = [
        {"obstacles": n, "steps_per_s": batched_rate(n, num_envs, seconds, repeats, config)} for n in obstacles
    ]
    return by_batch, by_obstacles


def format_scale_tables(by_batch: list[dict[str, float]], by_obstacles: list[dict[str, float]]) -> tuple[str, str]:
    """The two scaling tables: per-world cost in microseconds and the ratio to the first row."""
    b0 = by_batch[0]
    batch_cells = [
        [
            f"{r['batch']}",
            f"{r['steps_per_s']:,.0f}",
            f"{1e6 / r['steps_per_s']:.2f}",
            f"{r['steps_per_s'] / b0['steps_per_s']:.1f}x",
        ]
        for r in by_batch
    ]
    n0 = by_obstacles[0]
    obstacle_cells = [
        [
            f"{r['obstacles']}",
            f"{r['steps_per_s']:,.0f}",
            f"{1e6 / r['steps_per_s']:.2f}",
            f"{n0['steps_per_s'] / r['steps_per_s']:.2f}x",
        ]
        for r in by_obstacles
    ]
    return (
        markdown_table(
            ["batch size B", "env steps/s", "µs per world step", f"speedup over B={b0['batch']}"], batch_cells
        ),
        markdown_table(
            ["obstacles N", "env steps/s", "µs per world step", f"cost / N={n0['obstacles']}"], obstacle_cells
        ),
    )


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench scale``: checks the arguments (obstacle counts capped at what the world takes), measures
    and prints the two tables."""
    if min(args.batch_sizes) < 1 or args.num_envs < 1 or args.seconds <= 0 or args.repeats < 1:
        parser.error("--batch-sizes, --num-envs and --repeats must be >= 1, --seconds > 0")
    if min(args.obstacles) < 0 or args.n_obstacles < 0:
        parser.error("--obstacles and --n-obstacles must be >= 0")
    world, fit = WorldConfig(), max_obstacles()
    if args.n_obstacles > fit:
        parser.error(f"--n-obstacles must be <= {fit} (the most the default world takes)")
    obstacles = list(dict.fromkeys(min(n, fit) for n in args.obstacles))
    by_batch, by_obstacles = bench_scale(
        args.batch_sizes, obstacles, args.n_obstacles, args.num_envs, args.seconds, args.repeats, env_config(args)
    )
    print(f"# uavexp-bench scale ({machine()}; {env_label(args)}; batched env, random actions; best of {args.repeats})")
    print(
        f"\nThe default {world.size_m:g} m world takes at most {fit} obstacles ({MAX_GROUND_FILL:.0%} of the ground "
        f"at the {world.obstacle_size_min_m:g} m minimum footprint, uavexp.sim.config.MAX_GROUND_FILL)."
    )
    over = [n for n in args.obstacles if n > fit]
    if over:
        print(f"Note: {', '.join(map(str, over))} obstacles do not fit; measured {fit} instead.")
    batch_table, obstacle_table = format_scale_tables(by_batch, by_obstacles)
    print(f"\n## Env steps/s against batch size B ({args.n_obstacles} obstacles)\n")
    print(batch_table)
    print(f"\n## Env steps/s against obstacle count N (B = {args.num_envs})\n")
    print(obstacle_table)
