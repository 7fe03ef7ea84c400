"""``uavexp-bench``: throughput benchmarks, measured side by side in one run.

Example:
    uavexp-bench env                 # single env, sync vector env of 64, batched env of 64; 0/5/10 obstacles
    uavexp-bench env --num-envs 256 --obstacles 0 10 50
    uavexp-bench train               # PPO env steps/s: DummyVecEnv of single envs vs the batched VecEnv
    uavexp-bench eval                # evaluation episodes/s: one at a time vs batched
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor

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


def _recipe() -> Any:
    """The default recipe's config (``conf/``), as ``uavexp-train`` composes it."""
    from uavexp.cli import compose
    from uavexp.config import to_typed

    return to_typed(compose("config", []))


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


def bench_train(steps: int) -> list[dict[str, Any]]:
    """PPO env steps/s with the default recipe's hyperparameters, on both kinds of vectorised env."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env

    from uavexp.agents.learned import make_model
    from uavexp.envs.sb3 import UAVNavVecEnv
    from uavexp.train import sim_config

    cfg = _recipe()
    torch.set_num_threads(os.cpu_count() or 1)
    n = cfg.train.n_envs
    makers = {
        f"DummyVecEnv of {n} single envs": lambda: make_vec_env(
            ENV_ID, n_envs=n, seed=0, env_kwargs={"config": sim_config(cfg)}
        ),
        f"batched UAVNavVecEnv of {n}": lambda: VecMonitor(UAVNavVecEnv(n, config=sim_config(cfg))),
    }
    rows = []
    for name, make in makers.items():
        env = _TimedVecEnv(make())
        model = make_model(cfg.algo, env, seed=0)
        model.learn(cfg.algo.kwargs.get("n_steps", 2048) * n)  # warm-up: one rollout and update
        env.seconds = 0.0
        t0 = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
        rows.append({"env": name, "steps_per_s": steps / wall, "env_share": env.seconds / wall, "wall_s": wall})
        env.close()
    return rows


def bench_eval(episodes: int) -> list[dict[str, Any]]:
    """Evaluation episodes/s of an (untrained) recipe PPO model: one episode at a time vs batched."""
    import torch

    from uavexp.agents.learned import make_model
    from uavexp.envs.sb3 import UAVNavVecEnv
    from uavexp.evaluate import run_episodes
    from uavexp.train import sim_config

    cfg = _recipe()
    torch.set_num_threads(os.cpu_count() or 1)
    sim_cfg = sim_config(cfg)
    model = make_model(cfg.algo, UAVNavVecEnv(1, config=sim_cfg), seed=0)
    rows = []
    for name, batch in (("one at a time", 1), (f"batched ({cfg.eval.batch_size})", cfg.eval.batch_size)):
        t0 = time.perf_counter()
        df = run_episodes(model, sim_cfg, 5, range(cfg.eval.seed, cfg.eval.seed + episodes), batch_size=batch)
        wall = time.perf_counter() - t0
        rows.append({"mode": name, "episodes_per_s": episodes / wall, "steps_per_s": df["steps"].sum() / wall})
    return rows


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table: the first column left-aligned, the numbers right-aligned."""
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def machine() -> str:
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
    train = sub.add_parser("train", help="PPO env steps/s: DummyVecEnv of single envs vs the batched VecEnv")
    train.add_argument("--steps", type=int, default=32_768, help="timed env steps per variant (after a warm-up)")
    ev = sub.add_parser("eval", help="evaluation episodes/s: one at a time vs batched")
    ev.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args(argv)
    if args.what == "train":
        if args.steps < 1:
            parser.error("--steps must be >= 1")
        rows = bench_train(args.steps)
        print(f"# uavexp-bench train ({machine()}; the default recipe, {args.steps} timed steps each)")
        cells = [[r["env"], f"{r['steps_per_s']:,.0f}", f"{r['env_share']:.0%}", f"{r['wall_s']:.1f}"] for r in rows]
        print(markdown_table(["vectorised env", "PPO env steps/s", "env share of training time", "wall (s)"], cells))
        print(f"\nbatched / DummyVecEnv: {rows[1]['steps_per_s'] / rows[0]['steps_per_s']:.2f}x")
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
        rows = bench_env(args.obstacles, args.num_envs, args.seconds, args.repeats)
        print(f"# uavexp-bench env ({machine()}; random actions; best of {args.repeats})")
        print(format_env_table(rows, args.num_envs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
