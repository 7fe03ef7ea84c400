"""``uavexp-bench protocol``: the shipped policy on the evaluation protocol of ``uavexp-eval``.

Times loading the shipped policy and evaluating it in this process (3 x 1000 episodes at 0, 5 and 10
obstacles, 1 torch thread) and prints its completion per obstacle count; with ``--command`` also the wall time
of ``uavexp-eval render.episodes=0`` as a new process::

    uavexp-bench protocol [--command]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from uavexp.bench.recipe import recipe
from uavexp.bench.tables import machine, markdown_table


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

    cfg = recipe()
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


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``uavexp-bench protocol``: measures and prints the wall time of each part and the completion."""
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
