"""The tracking server under load: one joblib sweep of N small training jobs at once against a real
``mlflow server`` on PostgreSQL and on SQLite, then a check that nothing was lost.

Run from the repository's root (it starts everything itself and removes it afterwards)::

    .venv/bin/python tests/load.py --jobs 32

For each backend it starts the database (PostgreSQL: a throwaway cluster of :mod:`pg_helpers`; SQLite: a new
file) and ``mlflow server`` on it with artifacts served, runs ``uavexp-train -m seed=0,...,N-1
hydra/launcher=joblib hydra.launcher.n_jobs=N`` with tiny jobs, and reads the store back: one sweep parent,
N FINISHED children under it, each with every evaluation metric and its model, episode records and config.
It prints one row per backend: the sweep's wall time, what finished, what was lost, and the server's error
lines (5xx answers, ``database is locked``). N jobs at once on a 2-core machine is the point: the server's
load, not a fair share of the cores. Not a test (it takes minutes): docs/scaling_out.md quotes its output.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from mlflow.tracking import MlflowClient
from pg_helpers import Postgres, pg_bin
from runner_helpers import QUICK, MlflowServer, artifact_paths, run_cli, runs_of

#: A tiny job: what tests/test_concurrency.py runs four of.
JOB = [*QUICK, "train.n_envs=2", "train.timesteps=512", "train.torch_threads=1", "eval.episodes=4"]
JOB += ["eval.trajectories=0", "render.episodes=0", "hydra/launcher=joblib"]
#: What every child must have.
METRICS = [f"eval/obstacles_{n}/completion_rate" for n in (0, 5, 10)]
ARTIFACTS = {"config.yaml", "model/model.zip", "eval/episodes.csv", "eval/breakdown.csv"}
#: What the server's log says when it fails a request or its database locks.
ERRORS = re.compile(r"database is locked|\b50[0-9]\b|Traceback|OperationalError")


def run(backend: str, jobs: int, tmp: Path) -> dict[str, object]:
    """One sweep of ``jobs`` jobs against a server on ``backend``: what came of it."""
    pg = None
    if backend == "postgresql":
        bin_dir = pg_bin()
        if bin_dir is None:
            raise SystemExit("load.py: PostgreSQL's server binaries (initdb) are not installed")
        pg = Postgres(bin_dir)
        pg.create_database("mlflow")
        store = pg.url("mlflow")
    else:
        store = f"sqlite:///{tmp / 'server.db'}"
    server = MlflowServer(tmp, store, ["--artifacts-destination", str(tmp / "server-artifacts")])
    try:
        server.wait_healthy()
        work = tmp / "work"
        work.mkdir()
        seeds = ",".join(str(s) for s in range(jobs))
        args = ["-m", *JOB, f"hydra.launcher.n_jobs={jobs}", f"seed={seeds}", f"tracking.uri={server.url}"]
        t0 = time.perf_counter()
        proc = run_cli("uavexp-train", args, work, timeout=3600)
        wall = time.perf_counter() - t0
        client = MlflowClient(server.url)
        runs = runs_of(server.url)
        parents = [r for r in runs if r.data.tags.get("uavexp.kind") == "sweep"]
        children = [r for r in runs if r.data.tags.get("uavexp.kind") == "train"]
        whole = 0
        for c in children:
            has_metrics = all(m in c.data.metrics for m in METRICS)
            under_parent = len(parents) == 1 and c.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id
            if c.info.status == "FINISHED" and has_metrics and under_parent:
                whole += artifact_paths(client, c.info.run_id) >= ARTIFACTS
        errors = [line for line in (tmp / "server.log").read_text().splitlines() if ERRORS.search(line)]
        return {
            "backend": backend,
            "jobs": jobs,
            "exit": proc.returncode,
            "wall_s": wall,
            "parents": len(parents),
            "finished": sum(c.info.status == "FINISHED" for c in children),
            "whole": whole,
            "server_errors": len(errors),
            "first_error": errors[0][:160] if errors else "",
            "stderr": proc.stderr[-2000:] if proc.returncode else "",
        }
    finally:
        server.stop()
        if pg is not None:
            pg.stop()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tests/load.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=32, help="jobs of the sweep, all at once (default 32)")
    parser.add_argument("--backends", nargs="+", choices=["postgresql", "sqlite"], default=["postgresql", "sqlite"])
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"invalid --jobs={args.jobs}: give 1 or more")
    rows = []
    for backend in args.backends:
        tmp = Path(tempfile.mkdtemp(prefix=f"uavexp-load-{backend}-"))
        try:
            rows.append(run(backend, args.jobs, tmp))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        print(f"{backend}: done", file=sys.stderr, flush=True)
    print("| server backend | jobs at once | exit | sweep wall (s) | parents | FINISHED | whole | server errors |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['backend']} | {r['jobs']} | {r['exit']} | {r['wall_s']:.0f} | {r['parents']} | {r['finished']} | "
            f"{r['whole']} | {r['server_errors']} |"
        )
    for r in rows:
        if r["first_error"]:
            print(f"{r['backend']}: first server error line: {r['first_error']}")
        if r["stderr"]:
            print(f"{r['backend']}: the sweep's stderr ends:\n{r['stderr']}")
    ok = all(r["exit"] == 0 and r["parents"] == 1 and r["whole"] == r["jobs"] for r in rows)
    print("nothing lost" if ok else "NOT all jobs arrived whole")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
