"""``uavexp-bench``: throughput benchmarks, measured side by side in one run.

Example:
    uavexp-bench env                 # single env, sync vector env of 64, batched env of 64; 0/5/10 obstacles
    uavexp-bench env --num-envs 256 --obstacles 0 10 50
    uavexp-bench env --recipe --num-envs 16   # the default recipe's env (lookahead observation, planner selector)
    uavexp-bench train               # PPO env steps/s: SB3 on DummyVecEnv of single envs vs uavexp, batched env
    uavexp-bench train train.n_envs=32 algo.kwargs.n_steps=128   # a changed recipe (any uavexp-train override)
    uavexp-bench eval                # evaluation episodes/s: one at a time vs batched
    uavexp-bench protocol --command  # the shipped policy on uavexp-eval's 3 x 1000 episodes, and the command's wall
    uavexp-bench scale               # batched env steps/s against batch size (1..1024) and obstacle count (0..50)
    uavexp-bench profile             # cProfile of a short PPO training and of a batched evaluation: top functions
    uavexp-bench time-to-target      # training wall time to 90% completion on 5 obstacles, median of 3 seeds
    uavexp-bench time-to-target algo.kwargs.n_epochs=5 --seeds 0   # a changed recipe (overrides before --seeds)
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import os
import platform
import pstats
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor

import uavexp  # registers the env; its path locates the repository
from uavexp.envs import ENV_ID
from uavexp.sim.config import MAX_GROUND_FILL, WorldConfig


def _rate(step: Callable[[int], None], n_calls: int, env_steps_per_call: int, repeats: int) -> float:
    """Best of ``repeats`` timings of ``n_calls`` calls, in env steps per second."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(n_calls):
            step(k)
        best = min(best, time.perf_counter() - t0)
    return n_calls * env_steps_per_call / best


def bench_single(n_obstacles: int, steps: int, repeats: int, seed: int = 0, config: Any = None) -> float:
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


def format_env_table(rows: list[dict[str, float]], num_envs: int) -> str:
    lines = [
        f"| obstacles | single env (steps/s) | sync vector x{num_envs} (steps/s) "
        f"| batched x{num_envs} (steps/s) | batched / sync |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['obstacles']} | {r['single']:,.0f} | {r['sync']:,.0f} | {r['batched']:,.0f} "
            f"| {r['batched'] / r['sync']:.1f}x |"
        )
    return "\n".join(lines)


def _recipe(overrides: Sequence[str] = ()) -> Any:
    """The default recipe's config (``conf/``), as ``uavexp-train`` composes it (with its command-line overrides)."""
    from uavexp.cli import compose
    from uavexp.config import to_typed

    return to_typed(compose("config", list(overrides)))


class _TimedVecEnv(VecEnvWrapper):
    """Accumulates the wall time spent inside the wrapped env (reset and step)."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self) -> Any:
        t0 = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - t0
        return obs

    def step_wait(self) -> Any:
        t0 = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - t0
        return out


def _train_makers(cfg: Any) -> dict[str, Callable[[], Any]]:
    """The two vectorised training envs of ``bench_train``, by name: DummyVecEnv of single envs, batched VecEnv."""
    from stable_baselines3.common.env_util import make_vec_env

    from uavexp.envs.sb3 import UAVNavVecEnv

    n = cfg.train.n_envs
    return {
        f"DummyVecEnv of {n} single envs": lambda: make_vec_env(
            ENV_ID, n_envs=n, seed=0, env_kwargs={"config": cfg.sim()}
        ),
        f"batched UAVNavVecEnv of {n}": lambda: VecMonitor(UAVNavVecEnv(n, config=cfg.sim())),
    }


SB3_PPO, UAVEXP_PPO = "SB3's", "uavexp's"
"""The two PPO implementations ``bench_train`` measures: SB3's classes as they are, and ``make_model``'s
(SB3's PPO with :class:`~uavexp.agents.learned.FastRolloutPolicy` and the ``foreach`` Adam step: the same
numbers, bit for bit)."""


def _warm_model(cfg: Any, env: Any, fast: bool = True) -> Any:
    """A fresh recipe model on ``env`` (uavexp's, or SB3's as it is) after one warm-up rollout and update."""
    from uavexp.agents.learned import make_model

    model = make_model(cfg.algo, env, seed=0, fast=fast)
    model.learn(cfg.algo.kwargs.get("n_steps", 2048) * env.num_envs)
    return model


def bench_train(steps: int, threads: Sequence[int] | None = None, cfg: Any = None) -> list[dict[str, Any]]:
    """PPO env steps/s with the default recipe's hyperparameters: SB3's PPO on the DummyVecEnv of single envs
    (the baseline), uavexp's PPO on it, and uavexp's PPO on the batched VecEnv (what ``uavexp-train`` runs).

    ``threads``: torch thread counts to measure, each on all three (default: one per core); ``cfg``: the recipe
    (default: the default one).
    """
    import torch

    cfg = cfg or _recipe()
    dummy, batched = _train_makers(cfg).items()
    before = torch.get_num_threads()
    rows = []
    try:
        for n in threads or [os.cpu_count() or 1]:
            torch.set_num_threads(n)
            for (name, make), ppo in ((dummy, SB3_PPO), (dummy, UAVEXP_PPO), (batched, UAVEXP_PPO)):
                env = _TimedVecEnv(make())
                model = _warm_model(cfg, env, fast=ppo == UAVEXP_PPO)
                env.seconds = 0.0
                t0 = time.perf_counter()
                model.learn(steps, reset_num_timesteps=False)
                wall = time.perf_counter() - t0
                rows.append(
                    {
                        "threads": n,
                        "env": name,
                        "ppo": ppo,
                        "steps_per_s": steps / wall,
                        "env_share": env.seconds / wall,
                        "wall_s": wall,
                    }
                )
                env.close()
    finally:
        torch.set_num_threads(before)
    return rows


def format_train_table(rows: list[dict[str, Any]]) -> str:
    """The PPO table, one row per (torch threads, env, PPO), and per thread count the ratios to the baseline
    (SB3's PPO on the DummyVecEnv)."""
    cells = [
        [
            r["env"],
            r["ppo"],
            f"{r['threads']}",
            f"{r['steps_per_s']:,.0f}",
            f"{r['env_share']:.1%}",
            f"{r['wall_s']:.1f}",
        ]
        for r in rows
    ]
    header = ["vectorised env", "PPO", "torch threads", "PPO env steps/s", "env share of training time", "wall (s)"]
    lines = [markdown_table(header, cells), ""]
    counts = list(dict.fromkeys(r["threads"] for r in rows))
    for n in counts:
        base, dummy, batched = (r["steps_per_s"] for r in rows if r["threads"] == n)
        label = "" if len(counts) == 1 else f" ({n} torch thread{'s' if n != 1 else ''})"
        lines.append(
            f"batched, uavexp's PPO / DummyVecEnv, SB3's PPO{label}: {batched / base:.2f}x"
            f" (/ DummyVecEnv, uavexp's PPO: {batched / dummy:.2f}x)"
        )
    return "\n".join(lines)


def _eval_setup(cfg: Any) -> tuple[Any, Any]:
    """The recipe's sim config and an untrained recipe model, as ``bench_eval`` evaluates it."""
    from uavexp.agents.learned import make_model
    from uavexp.envs.sb3 import UAVNavVecEnv

    sim_cfg = cfg.sim()
    return sim_cfg, make_model(cfg.algo, UAVNavVecEnv(1, config=sim_cfg), seed=0)


def bench_eval(episodes: int) -> list[dict[str, Any]]:
    """Evaluation episodes/s of an (untrained) recipe PPO model: one episode at a time vs batched."""
    import torch

    from uavexp.evaluate import run_episodes

    cfg = _recipe()
    torch.set_num_threads(os.cpu_count() or 1)
    sim_cfg, model = _eval_setup(cfg)
    rows = []
    for name, batch in (("one at a time", 1), (f"batched ({cfg.eval.batch_size})", cfg.eval.batch_size)):
        t0 = time.perf_counter()
        df = run_episodes(model, sim_cfg, 5, range(cfg.eval.seed, cfg.eval.seed + episodes), batch_size=batch)
        wall = time.perf_counter() - t0
        rows.append({"mode": name, "episodes_per_s": episodes / wall, "steps_per_s": df["steps"].sum() / wall})
    return rows


def bench_protocol(command: bool) -> dict[str, Any]:
    """The shipped policy on the evaluation protocol of ``uavexp-eval`` (3 x 1000 episodes at 0, 5 and 10
    obstacles): seconds to load it and to evaluate it in this process, its completion per obstacle count, and
    with ``command`` the wall time of ``uavexp-eval render.episodes=0`` as a new process (imports, Hydra, the
    MLflow run and its files included; on a temporary SQLite store, after an untimed first run creates it)."""
    import subprocess
    import tempfile

    from uavexp.agents.learned import torch_threads
    from uavexp.evaluate import evaluate, summarize
    from uavexp.policies import load_policy

    cfg = _recipe()
    e = cfg.eval
    t0 = time.perf_counter()
    shipped = load_policy()
    load_s = time.perf_counter() - t0
    sim_cfg = cfg.in_env_of(shipped.config).sim()
    with torch_threads(1):
        t0 = time.perf_counter()
        records = evaluate(shipped.model, sim_cfg, e.obstacles, e.episodes, e.seed, e.batch_size, e.deterministic)
        eval_s = time.perf_counter() - t0
    summary = summarize(records)
    row: dict[str, Any] = {
        "episodes": len(records),
        "load_s": load_s,
        "eval_s": eval_s,
        "completion": dict(zip(summary["obstacles"], summary["completion_rate"])),
    }
    if command:
        script = Path(sys.executable).with_name("uavexp-eval")
        with tempfile.TemporaryDirectory() as tmp:
            argv = [str(script), "render.episodes=0", f"tracking.uri=sqlite:///{tmp}/mlflow.db"]
            for key in ("first_command_s", "command_s"):
                t0 = time.perf_counter()
                subprocess.run(argv, check=True, capture_output=True, cwd=tmp)
                row[key] = time.perf_counter() - t0
    return row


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


def profile_train(steps: int, cfg: Any) -> tuple[pstats.Stats, int]:
    """cProfile of PPO training on the batched VecEnv (after a warm-up rollout), and the env steps it ran.

    Training runs whole rollouts: at least ``steps``, rounded up to ``n_steps * n_envs``.
    """
    make = _train_makers(cfg)[f"batched UAVNavVecEnv of {cfg.train.n_envs}"]
    env = make()
    model = _warm_model(cfg, env)
    before = model.num_timesteps
    prof = cProfile.Profile()
    prof.runcall(model.learn, steps, reset_num_timesteps=False)
    env.close()
    return pstats.Stats(prof), model.num_timesteps - before


def profile_eval(episodes: int, cfg: Any) -> pstats.Stats:
    """cProfile of a batched evaluation of ``episodes`` episodes at 5 obstacles (untrained recipe model)."""
    from uavexp.evaluate import run_episodes

    sim_cfg, model = _eval_setup(cfg)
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


def function_name(func: tuple[str, int, str]) -> str:
    """``file:line(function)`` as pstats names it, with a short file; built-ins by their own name."""
    filename, line, name = func
    if filename == "~":  # built-ins and C functions
        return name
    return f"{_where(filename)}:{line}({name})"


def top_functions(stats: pstats.Stats, sort: str, n: int) -> list[dict[str, Any]]:
    """The ``n`` functions with the most ``sort`` time ("cumtime" or "tottime"), with their share of the total."""
    total = stats.total_tt or 1e-12
    rows = [
        {"function": function_name(func), "calls": nc, "tottime": tt, "cumtime": ct}
        for func, (_cc, nc, tt, ct, _callers) in stats.stats.items()
    ]
    rows.sort(key=lambda r: r[sort], reverse=True)
    for r in rows:
        r["share"] = r[sort] / total
    return rows[:n]


def format_profile_table(rows: list[dict[str, Any]], sort: str) -> str:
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
    print(f"\n## {title}: {stats.total_tt:.2f} s profiled\n")
    for sort, label in (("cumtime", "cumulative"), ("tottime", "total (own)")):
        print(f"Top {top} by {label} time:\n")
        print(format_profile_table(top_functions(stats, sort, top), sort))
        print()


def time_to_target(
    cfg: Any, target: float, check_every: int, eval_seeds: Sequence[int], max_steps: int
) -> dict[str, Any]:
    """Train the recipe with ``cfg.seed`` until the completion on ``eval_seeds`` (5 obstacles) reaches ``target``.

    Training runs in chunks of ``check_every`` env steps (whole rollouts); each chunk is followed by an
    evaluation, whose time counts in ``total_s`` but not in ``train_s``.
    """
    from uavexp.evaluate import run_episodes
    from uavexp.train import make_train_env, new_model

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
    return f"{100 * x:g}%"


def format_time_to_target(rows: list[dict[str, Any]]) -> str:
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


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table: the first column left-aligned, the numbers right-aligned."""
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def _threads(cfg: Any, torch_threads: int | None) -> int:
    """Torch threads as ``uavexp-train`` picks them for one job, unless given."""
    import torch

    from uavexp.train import set_threads

    if torch_threads is None:
        return set_threads(cfg, 1)
    torch.set_num_threads(torch_threads)
    return torch_threads


def _recipe_or_exit(parser: argparse.ArgumentParser, overrides: Sequence[str]) -> Any:
    from uavexp.cli import one_line

    try:
        return _recipe(overrides)
    except Exception as e:  # composition, parse and validation errors of every kind
        parser.error(one_line(e))


def _recipe_label(overrides: Sequence[str]) -> str:
    return "the default recipe" + (f" with {' '.join(overrides)}" if overrides else "")


def _env_config(args: argparse.Namespace) -> Any:
    """The default recipe's SimConfig with ``--recipe``, else None (the env's defaults)."""
    if not args.recipe:
        return None

    return _recipe().sim()


def _env_label(args: argparse.Namespace) -> str:
    if not args.recipe:
        return "the env's defaults"
    cfg = _recipe()
    return f"the default recipe's env: {cfg.world.observation} observation, {cfg.selector.metric} selector"


def main_scale(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if min(args.batch_sizes) < 1 or args.num_envs < 1 or args.seconds <= 0 or args.repeats < 1:
        parser.error("--batch-sizes, --num-envs and --repeats must be >= 1, --seconds > 0")
    if min(args.obstacles) < 0 or args.n_obstacles < 0:
        parser.error("--obstacles and --n-obstacles must be >= 0")
    world, fit = WorldConfig(), max_obstacles()
    if args.n_obstacles > fit:
        parser.error(f"--n-obstacles must be <= {fit} (the most the default world takes)")
    obstacles = list(dict.fromkeys(min(n, fit) for n in args.obstacles))
    by_batch, by_obstacles = bench_scale(
        args.batch_sizes, obstacles, args.n_obstacles, args.num_envs, args.seconds, args.repeats, _env_config(args)
    )
    print(
        f"# uavexp-bench scale ({machine()}; {_env_label(args)}; batched env, random actions; best of {args.repeats})"
    )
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


def main_profile(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.steps < 1 or args.episodes < 1 or args.top < 1:
        parser.error("--steps, --episodes and --top must be >= 1")
    if args.torch_threads is not None and args.torch_threads < 1:
        parser.error("--torch-threads must be >= 1")
    cfg = _recipe_or_exit(parser, args.overrides)
    threads = _threads(cfg, args.torch_threads)
    train_stats, train_steps = profile_train(args.steps, cfg)
    eval_stats = profile_eval(args.episodes, cfg)
    print(f"# uavexp-bench profile ({machine()}; {_recipe_label(args.overrides)}; torch threads {threads})")
    print(
        "\ncProfile adds a cost to every Python call, so Python-heavy code (the env) looks more expensive than it is;"
        " `uavexp-bench train` gives the unprofiled env share."
    )
    n = cfg.train.n_envs
    title = f"PPO training, {train_steps:,} env steps (whole rollouts) on the batched UAVNavVecEnv of {n}"
    print_profile(title, train_stats, args.top)
    batch = min(cfg.eval.batch_size, args.episodes)
    print_profile(f"Evaluation, {args.episodes:,} episodes at 5 obstacles, batched {batch}", eval_stats, args.top)


def main_time_to_target(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    from uavexp.train import make_train_env

    if not 0 < args.target <= 1:
        parser.error("--target must be in (0, 1]")
    if args.check_every < 1 or args.episodes < 1 or args.max_steps < 1:
        parser.error("--check-every, --episodes and --max-steps must be >= 1")
    if not args.seeds or min(args.seeds) < 0:
        parser.error("--seeds must be >= 0")
    if args.torch_threads is not None and args.torch_threads < 1:
        parser.error("--torch-threads must be >= 1")
    cfg = _recipe_or_exit(parser, args.overrides)
    try:
        cfgs = [dataclasses.replace(cfg, seed=s) for s in args.seeds]
    except ValueError as e:
        parser.error(str(e))
    threads = _threads(cfg, args.torch_threads)
    # Validation worlds, as uavexp-train's periodic evaluation: after the test seeds, apart from the training seeds.
    first = cfg.eval.seed + cfg.eval.episodes
    eval_seeds = range(first, first + args.episodes)
    _warm_model(cfg, make_train_env(cfg))  # untimed: torch's first-call costs would fall on the first seed only
    rows = [time_to_target(c, args.target, args.check_every, eval_seeds, args.max_steps) for c in cfgs]
    print(
        f"# uavexp-bench time-to-target ({machine()}; {_recipe_label(args.overrides)}; torch threads {threads})\n\n"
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


def main_protocol(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    r = bench_protocol(args.command)
    print(f"# uavexp-bench protocol ({machine()}; the shipped policy, {r['episodes']:,} episodes, 1 torch thread)")
    command = "`uavexp-eval render.episodes=0`"
    cells = [
        ["load the shipped policy", f"{r['load_s']:.2f}"],
        ["evaluate (in this process)", f"{r['eval_s']:.2f}"],
        ["load + evaluate", f"{r['load_s'] + r['eval_s']:.2f}"],
    ]
    if "command_s" in r:
        cells.append([f"{command}, first run (creates the store)", f"{r['first_command_s']:.2f}"])
        cells.append([f"{command} (a new process, MLflow run included)", f"{r['command_s']:.2f}"])
    print(markdown_table(["part", "wall (s)"], cells))
    print("\ncompletion: " + ", ".join(f"{n} obstacles {c:.1%}" for n, c in r["completion"].items()))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="uavexp-bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    env = sub.add_parser("env", help="env steps/s: single, Gymnasium sync vector, batched vector env")
    env.add_argument("--obstacles", type=int, nargs="+", default=[0, 5, 10])
    env.add_argument("--num-envs", type=int, default=64)
    env.add_argument("--seconds", type=float, default=1.0, help="approximate length of each timing")
    env.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    env.add_argument("--recipe", action="store_true", help="the default recipe's env (conf/), not the env's defaults")
    train = sub.add_parser("train", help="PPO env steps/s: SB3 on a DummyVecEnv vs uavexp on the batched env")
    train.add_argument("--steps", type=int, default=32_768, help="timed env steps per variant (after a warm-up)")
    train.add_argument(
        "--torch-threads", type=int, nargs="+", default=None, help="thread counts to measure (default: one per core)"
    )
    ev = sub.add_parser("eval", help="evaluation episodes/s: one at a time vs batched")
    ev.add_argument("--episodes", type=int, default=200)
    protocol = sub.add_parser("protocol", help="the shipped policy on uavexp-eval's 3 x 1000 episodes: load, evaluate")
    protocol.add_argument(
        "--command", action="store_true", help="also time the uavexp-eval command (a new process, an MLflow run)"
    )
    scale = sub.add_parser("scale", help="batched env steps/s against batch size and against obstacle count")
    scale.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 4, 16, 64, 256, 1024])
    scale.add_argument("--n-obstacles", type=int, default=5, help="obstacles of the batch-size table")
    scale.add_argument("--obstacles", type=int, nargs="+", default=[0, 5, 10, 20, 50])
    scale.add_argument("--num-envs", type=int, default=64, help="batch size of the obstacle-count table")
    scale.add_argument("--seconds", type=float, default=1.0, help="approximate length of each timing")
    scale.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    scale.add_argument("--recipe", action="store_true", help="the default recipe's env (conf/), not the env's defaults")
    prof = sub.add_parser("profile", help="cProfile of PPO training on the batched VecEnv and of batched evaluation")
    prof.add_argument("--steps", type=int, default=32_768, help="profiled env steps of training (after a warm-up)")
    prof.add_argument("--episodes", type=int, default=1000, help="profiled evaluation episodes")
    prof.add_argument("--top", type=int, default=25, help="functions per table")
    tt = sub.add_parser("time-to-target", help="training wall time to a completion rate on 5 obstacles")
    tt.add_argument("--target", type=float, default=0.9, help="completion rate to reach, in (0, 1]")
    tt.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    tt.add_argument("--check-every", type=int, default=25_000, help="env steps between evaluations")
    tt.add_argument("--episodes", type=int, default=200, help="validation episodes per evaluation")
    tt.add_argument("--max-steps", type=int, default=600_000, help="give up after this many env steps")
    for p in (prof, tt):
        p.add_argument("--torch-threads", type=int, default=None, help="default: as uavexp-train (the recipe's)")
    for p in (train, prof, tt):
        p.add_argument("overrides", nargs="*", help="recipe overrides (key=value), before any --seeds")
    args = parser.parse_args(argv)
    if args.what in _MAINS:
        _MAINS[args.what](parser, args)
        return 0
    if args.what == "train":
        if args.steps < 1:
            parser.error("--steps must be >= 1")
        if args.torch_threads is not None and min(args.torch_threads) < 1:
            parser.error("--torch-threads must be >= 1")
        rows = bench_train(args.steps, args.torch_threads, _recipe_or_exit(parser, args.overrides))
        print(f"# uavexp-bench train ({machine()}; {_recipe_label(args.overrides)}, {args.steps} timed steps each)")
        print(format_train_table(rows))
    elif args.what == "eval":
        if args.episodes < 1:
            parser.error("--episodes must be >= 1")
        rows = bench_eval(args.episodes)
        print(f"# uavexp-bench eval ({machine()}; {args.episodes} episodes, 5 obstacles, untrained recipe PPO)")
        cells = [[r["mode"], f"{r['episodes_per_s']:,.1f}", f"{r['steps_per_s']:,.0f}"] for r in rows]
        print(markdown_table(["mode", "episodes/s", "env steps/s"], cells))
        print(f"\nbatched / one at a time: {rows[1]['episodes_per_s'] / rows[0]['episodes_per_s']:.1f}x")
    elif args.what == "env":
        if args.num_envs < 1 or args.seconds <= 0 or args.repeats < 1 or min(args.obstacles) < 0:
            parser.error("--num-envs and --repeats must be >= 1, --seconds > 0, --obstacles >= 0")
        rows = bench_env(args.obstacles, args.num_envs, args.seconds, args.repeats, _env_config(args))
        print(f"# uavexp-bench env ({machine()}; {_env_label(args)}; random actions; best of {args.repeats})")
        print(format_env_table(rows, args.num_envs))
    return 0


_MAINS: dict[str, Callable[[argparse.ArgumentParser, argparse.Namespace], None]] = {
    "scale": main_scale,
    "profile": main_profile,
    "time-to-target": main_time_to_target,
    "protocol": main_protocol,
}

if __name__ == "__main__":
    raise SystemExit(main())
