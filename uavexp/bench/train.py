"""``uavexp-bench train``: PPO env steps/s with the recipe's hyperparameters, per torch thread count (another
algorithm's with ``algo=NAME``, e.g. ``algo=recurrent_ppo``: sb3-contrib's class as it is against uavexp's).

Measures, after a one-rollout warm-up each, SB3's PPO on a DummyVecEnv of single envs (the baseline), uavexp's
PPO on it, and uavexp's PPO on the batched VecEnv (what ``uavexp-train`` runs), with the share of the training
time spent in the env::

    uavexp-bench train --steps 32768 [--torch-threads 1 2] [recipe overrides, e.g. train.n_envs=32]

With ``--stack K`` (PPO), a fourth variant: K training seeds of the recipe on K batched envs, updated
together (:mod:`uavexp.agents.stacked`), ``--steps`` each; its steps/s counts every seed's steps.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from typing import Any, cast

from stable_baselines3.common.vec_env import VecEnvWrapper

from uavexp.bench.models import train_makers, warm_model
from uavexp.bench.recipe import recipe, recipe_label, recipe_or_exit
from uavexp.bench.tables import machine, markdown_table

SB3_PPO, UAVEXP_PPO, STACKED = "SB3's", "uavexp's", "uavexp's, seeds stacked"
"""The two PPO implementations ``bench_train`` measures: SB3's classes as they are, and ``make_model``'s
(SB3's PPO with :class:`~uavexp.agents.learned.FastRolloutPolicy` and the ``foreach`` Adam step: the same
numbers, bit for bit)."""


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


def bench_train(
    steps: int, threads: Sequence[int] | None = None, cfg: Any = None, stack: int = 0
) -> list[dict[str, Any]]:
    """PPO env steps/s with the default recipe's hyperparameters: SB3's PPO on the DummyVecEnv of single envs
    (the baseline), uavexp's PPO on it, and uavexp's PPO on the batched VecEnv (what ``uavexp-train`` runs).

    ``threads``: torch thread counts to measure, each on all three (default: one per core); ``cfg``: the recipe
    (default: the default one); ``stack``: with K >= 2, also K seeds updated together, ``steps`` each.
    """
    import torch

    from uavexp.agents.registry import spec

    cfg = cfg or recipe()
    algo = spec(cfg.algo.name).class_name  # the tables name the algorithm (PPO, RecurrentPPO, ...)
    dummy, batched = train_makers(cfg).items()
    before = torch.get_num_threads()
    rows = []
    try:
        for n in threads or [os.cpu_count() or 1]:
            torch.set_num_threads(n)
            for (name, make), ppo in ((dummy, SB3_PPO), (dummy, UAVEXP_PPO), (batched, UAVEXP_PPO)):
                env = _TimedVecEnv(make())
                model = warm_model(cfg, env, fast=ppo == UAVEXP_PPO)
                env.seconds = 0.0
                t0 = time.perf_counter()
                model.learn(steps, reset_num_timesteps=False)
                wall = time.perf_counter() - t0
                rows.append(
                    {
                        "threads": n,
                        "algo": algo,
                        "env": name,
                        "ppo": ppo,
                        "steps_per_s": steps / wall,
                        "env_share": env.seconds / wall,
                        "wall_s": wall,
                    }
                )
                env.close()
            if stack > 1:
                rows.append({"threads": n, "algo": algo, **_stacked_row(cfg, batched[1], stack, steps)})
    finally:
        torch.set_num_threads(before)
    return rows


def _stacked_row(cfg: Any, make: Any, k: int, steps: int) -> dict[str, Any]:
    """``k`` warm recipe models (seeds 0..k-1) trained ``steps`` each by :func:`learn_stacked`."""
    from stable_baselines3 import PPO

    from uavexp.agents.learned import make_model
    from uavexp.agents.stacked import learn_stacked

    envs = [_TimedVecEnv(make()) for _ in range(k)]
    models = [cast(PPO, make_model(cfg.algo, env, seed=s, fast=True)) for s, env in enumerate(envs)]
    learn_stacked(models, cast(Any, models[0]).n_steps * envs[0].num_envs)  # the warm-up rollout and update
    for env in envs:
        env.seconds = 0.0
    t0 = time.perf_counter()
    learn_stacked(models, steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    for env in envs:
        env.close()
    return {
        "env": f"{k} x batched UAVNavVecEnv of {envs[0].num_envs}",
        "ppo": STACKED,
        "steps_per_s": k * steps / wall,
        "env_share": sum(env.seconds for env in envs) / wall,
        "wall_s": wall,
    }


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
    algo = rows[0].get("algo", "PPO") if rows else "PPO"
    header = ["vectorised env", algo, "torch threads", f"{algo} env steps/s", "env share of training time", "wall (s)"]
    lines = [markdown_table(header, cells), ""]
    counts = list(dict.fromkeys(r["threads"] for r in rows))
    for n in counts:
        base, dummy, batched, *stacked = (r["steps_per_s"] for r in rows if r["threads"] == n)
        label = "" if len(counts) == 1 else f" ({n} torch thread{'s' if n != 1 else ''})"
        lines.append(
            f"batched, uavexp's {algo} / DummyVecEnv, SB3's {algo}{label}: {batched / base:.2f}x"
            f" (/ DummyVecEnv, uavexp's {algo}: {batched / dummy:.2f}x)"
        )
        if stacked:
            lines.append(
                f"seeds stacked / batched, uavexp's {algo}{label}: {stacked[0] / batched:.2f}x"
                f" (/ DummyVecEnv, SB3's {algo}: {stacked[0] / base:.2f}x)"
            )
    return "\n".join(lines)


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench train``: checks the arguments, composes the recipe, measures and prints the PPO table."""
    if args.steps < 1:
        parser.error("--steps must be >= 1")
    if args.torch_threads is not None and min(args.torch_threads) < 1:
        parser.error("--torch-threads must be >= 1")
    if args.record and (args.overrides or 2 not in (args.torch_threads or [])):
        parser.error("--record measures the target's case: the default recipe (no overrides), --torch-threads 2")
    if args.stack < 0 or args.stack == 1:
        parser.error("--stack must be 0 (no stacked variant) or >= 2 seeds")
    cfg = recipe_or_exit(parser, args.overrides)
    if args.stack and cfg.algo.name != "ppo":  # MaskablePPO stacks too, but its DummyVecEnv rows have no masks
        parser.error(f"--stack is for PPO only, not algo={cfg.algo.name}")
    rows = bench_train(args.steps, args.torch_threads, cfg, stack=args.stack)
    print(f"# uavexp-bench train ({machine()}; {recipe_label(args.overrides)}, {args.steps} timed steps each)")
    print(format_train_table(rows))
    if args.record:
        from uavexp.bench import targets

        base, _, batched, *_ = (r["steps_per_s"] for r in rows if r["threads"] == 2)
        targets.report(args.targets_file, {"ppo_vs_sb3": batched / base})
