"""``uavexp-bench``: throughput benchmarks, measured side by side in one run.

The command line of every sub-command: its arguments here, its measurement and report in the module of the
same name (:mod:`uavexp.bench.env`, ...), imported only when it runs so that ``--help`` stays fast.

Example:
    uavexp-bench env                 # single env, sync vector env of 64, batched env of 64; 0/5/10 obstacles
    uavexp-bench env --num-envs 256 --obstacles 0 10 50
    uavexp-bench env --recipe --num-envs 16   # the default recipe's env (lookahead observation, planner selector)
    uavexp-bench env --recipe world.observation=guided   # the recipe's env with an override (the shipped default's)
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
import importlib
from collections.abc import Sequence
from pathlib import Path

_MODULES = {
    "env": "env",
    "train": "train",
    "eval": "eval",
    "protocol": "protocol",
    "scale": "scale",
    "profile": "profile",
    "time-to-target": "time_to_target",
}
"""Each sub-command's module in :mod:`uavexp.bench`; its ``run(parser, args)`` checks, measures and prints."""


def build_parser() -> argparse.ArgumentParser:
    """The ``uavexp-bench`` parser: one sub-command per benchmark, its choice in ``args.what``."""
    parser = argparse.ArgumentParser(prog="uavexp-bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    env = sub.add_parser("env", help="env steps/s: single, Gymnasium sync vector, batched vector env")
    env.add_argument("--obstacles", type=int, nargs="+", default=[0, 5, 10])
    env.add_argument("--num-envs", type=int, default=64)
    env.add_argument("--cpu-time", action="store_true", help="time with the process's CPU time, not wall time")
    env.add_argument("--worlds", nargs="+", default=None, help="a row per world family (conf/world), not --obstacles")
    train = sub.add_parser("train", help="PPO env steps/s: SB3 on a DummyVecEnv vs uavexp on the batched env")
    train.add_argument("--steps", type=int, default=32_768, help="timed env steps per variant (after a warm-up)")
    train.add_argument(
        "--torch-threads", type=int, nargs="+", default=None, help="thread counts to measure (default: one per core)"
    )
    train.add_argument(
        "--stack", type=int, default=0, help="also K PPO seeds updated together (uavexp.agents.stacked), K >= 2"
    )
    ev = sub.add_parser("eval", help="evaluation episodes/s: one at a time vs batched")
    ev.add_argument("--episodes", type=int, default=200)
    protocol = sub.add_parser("protocol", help="the shipped policy on uavexp-eval's 3 x 1000 episodes: load, evaluate")
    protocol.add_argument(
        "--command", action="store_true", help="also time the uavexp-eval command against the imports (new processes)"
    )
    protocol.add_argument("--repeats", type=int, default=5, help="turns of the --command timings (medians)")
    protocol.add_argument("overrides", nargs="*", help="the protocol's overrides, e.g. eval.episodes=200")
    scale = sub.add_parser("scale", help="batched env steps/s against batch size and against obstacle count")
    scale.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 4, 16, 64, 256, 1024])
    scale.add_argument("--n-obstacles", type=int, default=5, help="obstacles of the batch-size table")
    scale.add_argument("--obstacles", type=int, nargs="+", default=[0, 5, 10, 20, 50])
    scale.add_argument("--num-envs", type=int, default=64, help="batch size of the obstacle-count table")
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
    for p in (env, scale):
        p.add_argument("--seconds", type=float, default=1.0, help="approximate length of each timing")
        p.add_argument("--repeats", type=int, default=3, help="best of this many timings")
        p.add_argument("--recipe", action="store_true", help="the default recipe's env (conf/), not the env's defaults")
    env.add_argument("overrides", nargs="*", help="with --recipe: its overrides, e.g. world.observation=guided")
    env.add_argument("--observations", nargs="+", default=None, help="batched only, a column per observation")
    for p in (env, train, protocol, tt):
        p.add_argument(
            "--record", action="store_true", help="write the measured target into the Targets table of --targets-file"
        )
        p.add_argument("--targets-file", type=Path, default=Path("BENCHMARKS.md"), help="default: ./BENCHMARKS.md")
    for p in (prof, tt):
        p.add_argument("--torch-threads", type=int, default=None, help="default: as uavexp-train (the recipe's)")
    for p in (train, prof, tt):
        p.add_argument("overrides", nargs="*", help="recipe overrides (key=value), before any --seeds")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``uavexp-bench``: parses ``argv`` (default: the command line) and runs the chosen benchmark; 0 when done.

    Bad arguments exit with status 2 (``argparse``'s ``parser.error``).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    importlib.import_module(f"uavexp.bench.{_MODULES[args.what]}").run(parser, args)
    return 0
