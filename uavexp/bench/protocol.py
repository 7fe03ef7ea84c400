"""``uavexp-bench protocol``: the shipped policy on the evaluation protocol of ``uavexp-eval``.

Times loading the shipped policy and evaluating it in this process (3 x 1000 episodes at 0, 5 and 10
obstacles, 1 torch thread) and prints its completion per obstacle count; with ``--command`` also, as new
processes taking turns ``--repeats`` times (the medians, and the ratio of each to the first), importing
torch, SB3 and MLflow, ``uavexp-eval`` with its defaults (replays included) and ``uavexp-eval
render.episodes=0``::

    uavexp-bench protocol [--command] [--repeats 5] [eval.episodes=200 ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavexp.bench.recipe import recipe, recipe_or_exit
from uavexp.bench.tables import machine, markdown_table


def bench_protocol(command: bool, repeats: int = 5, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The shipped policy on the evaluation protocol of ``uavexp-eval`` (3 x 1000 episodes at 0, 5 and 10
    obstacles): seconds to load it and to evaluate it in this process, its completion per obstacle count, and
    with ``command`` the wall times of :func:`time_commands`. ``overrides`` change the protocol as
    ``uavexp-eval``'s would (e.g. ``eval.episodes=200``); the commands are timed with the defaults."""
    from uavexp.agents.learned import torch_threads
    from uavexp.experiment.evaluate import evaluate
    from uavexp.policies import load_policy
    from uavexp.report.tables import summarize

    cfg = recipe(overrides)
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
        row["commands"] = time_commands(repeats)
    return row


#: The processes that ``--command`` times: the imports its target is relative to, and the two commands.
COMMANDS = {
    "import torch, SB3 and MLflow": ["-c", "import torch, stable_baselines3, mlflow"],
    "`uavexp-eval` (defaults, replays included)": [],
    "`uavexp-eval render.episodes=0`": ["render.episodes=0"],
}


def time_commands(repeats: int) -> dict[str, list[float]]:
    """Wall seconds of each of :data:`COMMANDS` as a new process, ``repeats`` times, taking turns (so that a
    change in the machine's load falls on all of them alike); on a temporary SQLite store that an untimed
    first run creates."""
    import subprocess
    import tempfile

    python = Path(sys.executable)
    script = python.with_name("uavexp-eval")
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    with tempfile.TemporaryDirectory() as tmp:
        store = [f"tracking.uri=sqlite:///{tmp}/mlflow.db"]
        subprocess.run([str(script), "render.episodes=0", *store], check=True, capture_output=True, cwd=tmp)
        for _ in range(repeats):
            for name, args in COMMANDS.items():
                argv = [str(python), *args] if args[:1] == ["-c"] else [str(script), *args, *store]
                t0 = time.perf_counter()
                subprocess.run(argv, check=True, capture_output=True, cwd=tmp)
                times[name].append(time.perf_counter() - t0)
    return times


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench protocol``: measures and prints the wall time of each part and the completion."""
    recipe_or_exit(parser, args.overrides)  # a bad override: one line, exit 2
    if args.record and args.overrides:
        parser.error("--record measures the target's case: the protocol's defaults (no overrides)")
    r = bench_protocol(args.command, args.repeats, args.overrides)
    print(f"# uavexp-bench protocol ({machine()}; the shipped policy, {r['episodes']:,} episodes, 1 torch thread)")
    cells = [
        ["load the shipped policy", f"{r['load_s']:.2f}"],
        ["evaluate (in this process)", f"{r['eval_s']:.2f}"],
        ["load + evaluate", f"{r['load_s'] + r['eval_s']:.2f}"],
    ]
    print(markdown_table(["part", "wall (s)"], cells))
    print("\ncompletion: " + ", ".join(f"{n} obstacles {c:.1%}" for n, c in r["completion"].items()))
    if "commands" in r:
        times = r["commands"]
        base = statistics.median(next(iter(times.values())))
        rows = [
            [
                name,
                ", ".join(f"{t:.2f}" for t in ts),
                f"{statistics.median(ts):.2f}",
                f"{statistics.median(ts) / base:.2f}",
            ]
            for name, ts in times.items()
        ]
        print(f"\nNew processes, taking turns {len(next(iter(times.values())))} times:\n")
        print(markdown_table(["process", "wall (s), each", "median (s)", "x imports"], rows))
    if args.record:
        from uavexp.bench import targets

        values = {"protocol": r["load_s"] + r["eval_s"]}
        if "commands" in r:
            medians = [statistics.median(ts) for ts in r["commands"].values()]
            values["eval_command"] = medians[1] / medians[0]
        targets.report(args.targets_file, values)
