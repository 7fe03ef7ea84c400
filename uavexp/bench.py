"""``uavexp-bench``: throughput benchmarks, measured side by side in one run.

Example:
    uavexp-bench env                 # single env, sync vector env of 64, batched env of 64; 0/5/10 obstacles
    uavexp-bench env --num-envs 256 --obstacles 0 10 50
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

import uavexp  # noqa: F401  (registers the env)
from uavexp.envs import ENV_ID


def _rate(step: Callable[[int], None], n_calls: int, env_steps_per_call: int, repeats: int) -> float:
    """Best of ``repeats`` timings of ``n_calls`` calls, in env steps per second."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(n_calls):
            step(k)
        best = min(best, time.perf_counter() - t0)
    return n_calls * env_steps_per_call / best


def bench_single(n_obstacles: int, steps: int, repeats: int, seed: int = 0) -> float:
    env = gym.make(ENV_ID, n_obstacles=n_obstacles)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 7, steps)

    def step(k: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[k])
        if terminated or truncated:
            env.reset()

    return _rate(step, steps, 1, repeats)


def bench_vector(n_obstacles: int, num_envs: int, steps: int, repeats: int, mode: str, seed: int = 0) -> float:
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=mode, n_obstacles=n_obstacles)
    envs.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 7, (steps, num_envs))

    def step(k: int) -> None:
        envs.step(actions[k])

    rate = _rate(step, steps, num_envs, repeats)
    envs.close()
    return rate


def bench_env(obstacles: Sequence[int], num_envs: int, seconds: float, repeats: int) -> list[dict[str, float]]:
    """Env steps/s with random actions: single env, Gymnasium sync vector env, batched vector env."""
    rows = []
    for n in obstacles:
        # Size each measurement to roughly ``seconds`` from a short probe.
        probe_single = bench_single(n, 200, 1)
        single = bench_single(n, max(200, int(probe_single * seconds)), repeats)
        sync_calls = max(5, int(single * seconds / num_envs))
        sync = bench_vector(n, num_envs, sync_calls, repeats, "sync")
        probe_batched = bench_vector(n, num_envs, 20, 1, "vector_entry_point")
        batched_calls = max(20, int(probe_batched * seconds / num_envs))
        batched = bench_vector(n, num_envs, batched_calls, repeats, "vector_entry_point")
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


def machine() -> str:
    import os

    cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="uavexp-bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    env = sub.add_parser("env", help="env steps/s: single, Gymnasium sync vector, batched vector env")
    env.add_argument("--obstacles", type=int, nargs="+", default=[0, 5, 10])
    env.add_argument("--num-envs", type=int, default=64)
    env.add_argument("--seconds", type=float, default=1.0, help="approximate length of each timing")
    env.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    args = parser.parse_args(argv)
    if args.what == "env":
        if args.num_envs < 1 or args.seconds <= 0 or args.repeats < 1 or min(args.obstacles) < 0:
            parser.error("--num-envs and --repeats must be >= 1, --seconds > 0, --obstacles >= 0")
        rows = bench_env(args.obstacles, args.num_envs, args.seconds, args.repeats)
        print(f"# uavexp-bench env ({machine()}; random actions; best of {args.repeats})")
        print(format_env_table(rows, args.num_envs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
