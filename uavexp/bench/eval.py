"""``uavexp-bench eval``: evaluation episodes/s of an untrained recipe PPO model, one at a time vs batched.

Runs ``--episodes`` episodes at 5 obstacles from the recipe's evaluation seed, first one episode at a time,
then in batches of the recipe's ``eval.batch_size``::

    uavexp-bench eval --episodes 200
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from uavexp.bench.models import eval_setup
from uavexp.bench.recipe import recipe
from uavexp.bench.tables import machine, markdown_table


def bench_eval(episodes: int) -> list[dict[str, Any]]:
    """Evaluation episodes/s of an (untrained) recipe PPO model: one episode at a time vs batched."""
    import torch

    from uavexp.experiment.evaluate import run_episodes

    cfg = recipe()
    torch.set_num_threads(os.cpu_count() or 1)
    sim_cfg, model = eval_setup(cfg)
    rows = []
    for name, batch in (("one at a time", 1), (f"batched ({cfg.eval.batch_size})", cfg.eval.batch_size)):
        t0 = time.perf_counter()
        df = run_episodes(model, sim_cfg, 5, range(cfg.eval.seed, cfg.eval.seed + episodes), batch_size=batch)
        wall = time.perf_counter() - t0
        rows.append({"mode": name, "episodes_per_s": episodes / wall, "steps_per_s": df["steps"].sum() / wall})
    return rows


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench eval``: checks the arguments, measures and prints the table and the batched speed-up."""
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    rows = bench_eval(args.episodes)
    print(f"# uavexp-bench eval ({machine()}; {args.episodes} episodes, 5 obstacles, untrained recipe PPO)")
    cells = [[r["mode"], f"{r['episodes_per_s']:,.1f}", f"{r['steps_per_s']:,.0f}"] for r in rows]
    print(markdown_table(["mode", "episodes/s", "env steps/s"], cells))
    print(f"\nbatched / one at a time: {rows[1]['episodes_per_s'] / rows[0]['episodes_per_s']:.1f}x")
