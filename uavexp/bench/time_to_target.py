"""``uavexp-bench time-to-target``: training wall time until the recipe reaches a completion rate, per seed.

Trains the recipe (as ``uavexp-train`` builds it) with each of ``--seeds``, evaluating on held-out validation
worlds at 5 obstacles after every ``--check-every`` env steps, until the completion reaches ``--target`` or
``--max-steps`` run out; prints a row per seed and the median::

    uavexp-bench time-to-target --target 0.9 --seeds 0 1 2 [--torch-threads 1] [recipe overrides before --seeds]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from uavexp.bench.models import warm_model
from uavexp.bench.recipe import pick_threads, recipe_label, recipe_or_exit
from uavexp.bench.tables import machine, markdown_table


def time_to_target(
    cfg: Any, target: float, check_every: int, eval_seeds: Sequence[int], max_steps: int
) -> dict[str, Any]:
    """Train the recipe with ``cfg.seed`` until the completion on ``eval_seeds`` (5 obstacles) reaches ``target``.

    Training runs in chunks of ``check_every`` env steps (whole rollouts); each chunk is followed by an
    evaluation, whose time counts in ``total_s`` but not in ``train_s``.
    """
    from uavexp.experiment.evaluate import run_episodes
    from uavexp.experiment.train import make_train_env, new_model

    t_start = time.perf_counter()
    # As uavexp-train builds them.
    env = make_train_env(cfg)
    model = new_model(cfg, env)
    train_s = time.perf_counter() - t_start
    best = completion = 0.0
    checks = 0
    while model.num_timesteps < max_steps:
        t0 = time.perf_counter()
        model.learn(min(check_every, max_steps - model.num_timesteps), reset_num_timesteps=checks == 0)
        train_s += time.perf_counter() - t0
        df = run_episodes(
            model, cfg.sim(), 5, eval_seeds, batch_size=cfg.eval.batch_size, deterministic=cfg.eval.deterministic
        )
        checks += 1
        completion = float((df["outcome"] == "success").mean())
        best = max(best, completion)
        print(
            f"seed {cfg.seed}: {model.num_timesteps:,} steps, {train_s:.1f} s training, completion {completion:.1%}",
            file=sys.stderr,
            flush=True,
        )
        if completion >= target:
            break
    env.close()
    return {
        "seed": cfg.seed,
        "reached": completion >= target,
        "steps": model.num_timesteps,
        "train_s": train_s,
        "total_s": time.perf_counter() - t_start,
        "completion": completion,
        "best": best,
        "checks": checks,
    }


def _percent(x: float) -> str:
    """A rate as a short percentage.

    >>> _percent(0.9), _percent(0.01)
    ('90%', '1%')
    """
    return f"{100 * x:g}%"


def format_time_to_target(rows: list[dict[str, Any]]) -> str:
    """The table of :func:`time_to_target` rows, one per seed; a seed that did not reach the target shows
    the steps it ran, lower bounds on its wall times and its best completion."""
    cells = []
    for r in rows:
        if r["reached"]:
            steps, wall, total, rate = f"{r['steps']:,}", f"{r['train_s']:.1f}", f"{r['total_s']:.1f}", ""
        else:
            # Training runs whole rollouts, so it may stop a little past --max-steps: the steps it did run.
            steps, wall, total = f"not reached within {r['steps']:,}", f"> {r['train_s']:.1f}", f"> {r['total_s']:.1f}"
            rate = f" (best {r['best']:.1%})"
        cells.append([f"{r['seed']}", steps, wall, total, f"{r['completion']:.1%}{rate}", f"{r['checks']}"])
    header = ["seed", "reached at (env steps)", "training wall (s)", "total wall incl. evaluation (s)"]
    return markdown_table([*header, "completion at last check", "checks"], cells)


def median_time_to_target(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Medians over the seeds, a seed that did not reach the target counting as infinitely slow."""

    def median(key: str) -> float:
        return float(np.median([r[key] if r["reached"] else np.inf for r in rows]))

    return {key: median(key) for key in ("train_s", "total_s", "steps")}


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench time-to-target``: checks the arguments, trains each seed after an untimed warm-up and
    prints the table and the median."""
    from uavexp.experiment.train import make_train_env

    if not 0 < args.target <= 1:
        parser.error("--target must be in (0, 1]")
    if args.check_every < 1 or args.episodes < 1 or args.max_steps < 1:
        parser.error("--check-every, --episodes and --max-steps must be >= 1")
    if not args.seeds or min(args.seeds) < 0:
        parser.error("--seeds must be >= 0")
    if args.torch_threads is not None and args.torch_threads < 1:
        parser.error("--torch-threads must be >= 1")
    if args.record and (args.overrides or args.target != 0.9 or len(args.seeds) < 3):
        parser.error("--record measures the target's case: the default recipe (no overrides), --target 0.9, 3 seeds")
    cfg = recipe_or_exit(parser, args.overrides)
    try:
        cfgs = [dataclasses.replace(cfg, seed=s) for s in args.seeds]
    except ValueError as e:
        parser.error(str(e))
    threads = pick_threads(cfg, args.torch_threads)
    # Validation worlds, as uavexp-train's periodic evaluation: after the test seeds, apart from the training seeds.
    first = cfg.eval.seed + cfg.eval.episodes
    eval_seeds = range(first, first + args.episodes)
    warm_model(cfg, make_train_env(cfg))  # untimed: torch's first-call costs would fall on the first seed only
    rows = [time_to_target(c, args.target, args.check_every, eval_seeds, args.max_steps) for c in cfgs]
    print(
        f"# uavexp-bench time-to-target ({machine()}; {recipe_label(args.overrides)}; torch threads {threads})\n\n"
        f"Completion >= {_percent(args.target)} on 5 obstacles, {args.episodes} validation episodes (seeds {first:,} "
        f"to {first + args.episodes - 1:,}) after every {args.check_every:,} env steps (rounded up to whole "
        f"rollouts), at most {args.max_steps:,} steps, after an untimed warm-up rollout. The training wall time "
        "includes building the env and the model and excludes the evaluations; the total includes them.\n"
    )
    print(format_time_to_target(rows))
    med = median_time_to_target(rows)
    seeds = f"{len(rows)} seed" + ("s" if len(rows) != 1 else "")
    if np.isfinite(med["train_s"]):
        print(
            f"\nmedian of {seeds}: {med['train_s']:.1f} s of training to {_percent(args.target)} completion "
            f"({med['total_s']:.1f} s with the evaluations, {med['steps']:,.0f} env steps)"
        )
    else:
        print(f"\nmedian of {seeds}: not reached within {args.max_steps:,} env steps")
    if args.record:
        from uavexp.bench import targets

        # A median not reached stands as the longest it trained: a lower bound, and above 60 s (not met).
        reached = med["train_s"] if np.isfinite(med["train_s"]) else max(r["train_s"] for r in rows)
        targets.report(args.targets_file, {"time_to_target": float(reached)})
