"""``uavexp-bench profile``: cProfile of a short PPO training and of a batched evaluation, top functions.

Profiles PPO training on the batched VecEnv (after a warm-up rollout) for ``--steps`` env steps and a batched
evaluation of ``--episodes`` episodes at 5 obstacles, and prints for each the ``--top`` functions by cumulative
and by own time::

    uavexp-bench profile --steps 32768 --episodes 1000 --top 25 [--torch-threads 1] [recipe overrides]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
from pathlib import Path
from typing import Any, Protocol, cast

import uavexp  # its path locates the repository
from uavexp.bench.models import eval_setup, train_makers, warm_model
from uavexp.bench.recipe import pick_threads, recipe_label, recipe_or_exit
from uavexp.bench.tables import machine, markdown_table


def profile_train(steps: int, cfg: Any) -> tuple[pstats.Stats, int]:
    """cProfile of PPO training on the batched VecEnv (after a warm-up rollout), and the env steps it ran.

    Training runs whole rollouts: at least ``steps``, rounded up to ``n_steps * n_envs``.
    """
    make = train_makers(cfg)[f"batched UAVNavVecEnv of {cfg.train.n_envs}"]
    env = make()
    model = warm_model(cfg, env)
    before = model.num_timesteps
    prof = cProfile.Profile()
    prof.runcall(model.learn, steps, reset_num_timesteps=False)
    env.close()
    return pstats.Stats(prof), model.num_timesteps - before


def profile_eval(episodes: int, cfg: Any) -> pstats.Stats:
    """cProfile of a batched evaluation of ``episodes`` episodes at 5 obstacles (untrained recipe model)."""
    from uavexp.experiment.evaluate import run_episodes

    sim_cfg, model = eval_setup(cfg)
    seeds = range(cfg.eval.seed, cfg.eval.seed + episodes)
    prof = cProfile.Profile()
    prof.runcall(run_episodes, model, sim_cfg, 5, seeds, batch_size=cfg.eval.batch_size)
    return pstats.Stats(prof)


def _where(filename: str) -> str:
    """A short location: package-relative inside site-packages, repository-relative for uavexp, else the name."""
    path = filename.replace("\\", "/")
    for marker in ("/site-packages/", "/dist-packages/"):
        if marker in path:
            return path.split(marker, 1)[1]
    try:
        return Path(filename).resolve().relative_to(Path(uavexp.__file__).resolve().parent.parent).as_posix()
    except ValueError:
        return Path(filename).name


class _StatsData(Protocol):
    """What ``pstats.Stats`` holds but typeshed leaves out: the total time and the per-function table."""

    total_tt: float
    stats: dict[tuple[str, int, str], tuple[int, int, float, float, dict[Any, Any]]]


def function_name(func: tuple[str, int, str]) -> str:
    """``file:line(function)`` as pstats names it, with a short file; built-ins by their own name.

    >>> function_name(("~", 0, "<built-in method time.perf_counter>"))
    '<built-in method time.perf_counter>'
    """
    filename, line, name = func
    if filename == "~":  # built-ins and C functions
        return name
    return f"{_where(filename)}:{line}({name})"


def top_functions(stats: pstats.Stats, sort: str, n: int) -> list[dict[str, Any]]:
    """The ``n`` functions with the most ``sort`` time ("cumtime" or "tottime"), with their share of the total."""
    data = cast(_StatsData, stats)  # typeshed's Stats has neither attribute
    total = data.total_tt or 1e-12
    rows: list[dict[str, Any]] = [
        {"function": function_name(func), "calls": nc, "tottime": tt, "cumtime": ct}
        for func, (_cc, nc, tt, ct, _callers) in data.stats.items()
    ]
    rows.sort(key=lambda r: r[sort], reverse=True)
    for r in rows:
        r["share"] = r[sort] / total
    return rows[:n]


def format_profile_table(rows: list[dict[str, Any]], sort: str) -> str:
    """A table of :func:`top_functions` rows: function, calls, own and cumulative seconds, share of the total."""
    cells = [
        [
            "`" + r["function"].replace("|", "\\|") + "`",
            f"{r['calls']:,}",
            f"{r['tottime']:.3f}",
            f"{r['cumtime']:.3f}",
            f"{r['share']:.1%}",
        ]
        for r in rows
    ]
    return markdown_table(["function", "calls", "tottime (s)", "cumtime (s)", f"{sort} share of total"], cells)


def print_profile(title: str, stats: pstats.Stats, top: int) -> None:
    """Prints a ``## title`` section: the ``top`` functions by cumulative time, then by own time."""
    print(f"\n## {title}: {cast(_StatsData, stats).total_tt:.2f} s profiled\n")  # typeshed's Stats lacks it
    for sort, label in (("cumtime", "cumulative"), ("tottime", "total (own)")):
        print(f"Top {top} by {label} time:\n")
        print(format_profile_table(top_functions(stats, sort, top), sort))
        print()


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench profile``: checks the arguments, profiles training and evaluation, prints both sections."""
    if args.steps < 1 or args.episodes < 1 or args.top < 1:
        parser.error("--steps, --episodes and --top must be >= 1")
    if args.torch_threads is not None and args.torch_threads < 1:
        parser.error("--torch-threads must be >= 1")
    cfg = recipe_or_exit(parser, args.overrides)
    threads = pick_threads(cfg, args.torch_threads)
    train_stats, train_steps = profile_train(args.steps, cfg)
    eval_stats = profile_eval(args.episodes, cfg)
    print(f"# uavexp-bench profile ({machine()}; {recipe_label(args.overrides)}; torch threads {threads})")
    print(
        "\ncProfile adds a cost to every Python call, so Python-heavy code (the env) looks more expensive than it is;"
        " `uavexp-bench train` gives the unprofiled env share."
    )
    n = cfg.train.n_envs
    title = f"PPO training, {train_steps:,} env steps (whole rollouts) on the batched UAVNavVecEnv of {n}"
    print_profile(title, train_stats, args.top)
    batch = min(cfg.eval.batch_size, args.episodes)
    print_profile(f"Evaluation, {args.episodes:,} episodes at 5 obstacles, batched {batch}", eval_stats, args.top)
