"""Command-line apps, and the one place that knows Hydra: ``uavexp-train``, ``uavexp-eval``, ``uavexp-report``,
``uavexp-sync``.

- :mod:`~uavexp.cli.compose`: the schemas registered with Hydra, composition, the command line's pre-check.
- :mod:`~uavexp.cli.jobs`: the train and eval jobs and their typed :class:`~uavexp.cli.jobs.Job` context (read
  once from Hydra; the Python API builds it from its composed config).
- :mod:`~uavexp.cli.guard`: a job's failures as the command's exit, its run ended.
- :mod:`~uavexp.cli.sweep`: the sweep callback (one parent run per ``-m`` multirun).
- :mod:`~uavexp.cli.experiment_file`: Hydra experiment files written from overrides (``uavexp-tune``'s best).

Before Hydra runs anything, every job of the command line (each combination
of a ``-m`` sweep) is composed and checked; a bad override, type or value
exits with status 2 and one line naming the key, and no run is created.

Examples:
    uavexp-train                                   # the recipe: PPO, 5 obstacles; eval on 0/5/10 x 1000
    uavexp-train train.timesteps=50000 reward=paper world=urban10
    uavexp-train -m reward=paper,shaped seed=0,1,2 hydra/launcher=joblib
    uavexp-train +experiment=paper_table2
    uavexp-eval                            # the shipped policy on the paper's protocol
    uavexp-eval run=<mlflow run id>        uavexp-eval model=outputs/.../model.zip        uavexp-eval policy=random
    uavexp-report experiment=reward_ablation
"""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Callable, Sequence

import hydra
from omegaconf import DictConfig

from uavexp import runtime
from uavexp.cli.compose import (
    CONFIG_MODULE,
    CONFIG_NAME,
    check_command_line,
    compose,
    compose_checked,
    compose_typed,
    die,
    expand_sweep,
    one_line,
    split_argv,
)
from uavexp.cli.guard import guarded
from uavexp.cli.jobs import Job, JobResult, JobRun, UserError, run_eval_job, run_train_job
from uavexp.cli.sweep import SweepCallback, undelivered_line

__all__ = [
    "CONFIG_MODULE",
    "JobResult",
    "JobRun",
    "SweepCallback",
    "UserError",
    "check_command_line",
    "compose",
    "compose_checked",
    "compose_typed",
    "die",
    "eval_main",
    "expand_sweep",
    "one_line",
    "report_main",
    "run_eval_job",
    "run_train_job",
    "split_argv",
    "sync_main",
    "train_main",
]


def _print_result(result: JobResult) -> float:
    from uavexp.report.tables import format_table

    print(format_table(result.summary))
    print(f"MLflow run {result.run_id} in {result.tracking_uri}")
    print(f"Dashboard: {dashboard_hint(result.tracking_uri, result.experiment_id)}")
    return float(result.summary["completion_rate"].mean())


def dashboard_hint(uri: str, exp_id: str) -> str:
    """Where the runs of experiment ``exp_id`` of store ``uri`` are seen: the URL, and for a database the
    command that serves it first.

    Example:
        >>> print(dashboard_hint("sqlite:////tmp/mlflow.db", "1"))
        mlflow ui --backend-store-uri sqlite:////tmp/mlflow.db --host 127.0.0.1 --port 5000, then open
        http://127.0.0.1:5000/#/experiments/1/runs?workflowType=machine_learning&viewStateShareKey=uavexp
    """
    from uavexp import tracking

    if uri.startswith(("http://", "https://")):
        return tracking.dashboard_url(uri, exp_id)
    server = "http://127.0.0.1:5000"
    return (
        f"mlflow ui --backend-store-uri {uri} --host 127.0.0.1 --port 5000, then open\n"
        f"{tracking.dashboard_url(server, exp_id)}"
    )


def _entry(prog: str, job: Callable[[DictConfig, Job, JobRun], JobResult]) -> Callable[[], None]:
    """A console script: check the command line, then run ``job`` as a Hydra app (each job of a ``-m`` sweep)."""

    @hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name=CONFIG_NAME, version_base="1.3")
    def app(dcfg: DictConfig) -> float:
        context = Job.from_hydra()  # Hydra's job context, read once: every layer below gets this object
        run = JobRun()  # the job's run once it starts: guarded ends it if the job fails
        # A job in a worker of the sweep's driver stops when the driver is gone.
        with runtime.driver_watched(os.environ.get(runtime.DRIVER_ENV) if context.multirun else None):
            return float(guarded(prog, lambda: _print_result(job(dcfg, context, run)), context, run))

    def main() -> None:
        check_command_line(prog, CONFIG_NAME, sys.argv[1:])
        app()
        # The objects made so far are left out of the cyclic garbage collection that Python runs at exit (over
        # everything torch, MLflow and Hydra made); atexit handlers and file closing run as before.
        gc.freeze()
        line = undelivered_line(prog)  # a sweep whose jobs went on through an outage: found by its callback
        if line is not None:
            print(line, file=sys.stderr)
            sys.exit(1)

    main.__doc__ = f"The ``{prog}`` command."
    return main


train_main = _entry("uavexp-train", run_train_job)
eval_main = _entry("uavexp-eval", run_eval_job)


def report_main(argv: Sequence[str] | None = None) -> None:
    """The ``uavexp-report`` command."""
    from uavexp.report.study import main

    sys.exit(main(sys.argv[1:] if argv is None else list(argv)))


def sync_main(argv: Sequence[str] | None = None) -> None:
    """The ``uavexp-sync`` command: deliver what a job kept on local disk while its tracking server was away.

    Example:
        uavexp-sync outputs/2026-12-17/10-00-00-cli/tracking-spool
        uavexp-sync DIR --tracking-uri http://127.0.0.1:5000 --wait 120
        uavexp-sync DIR1 DIR2                 # the folders of a sweep's jobs, as its last line names them
    """
    import argparse

    from uavexp import tracking

    parser = argparse.ArgumentParser(
        prog="uavexp-sync", description="Deliver the records a job kept while its tracking server was away."
    )
    parser.add_argument(
        "folder", nargs="+", help="a job's tracking-spool folder, or several (the failure message names them)"
    )
    parser.add_argument("--tracking-uri", default=None, help="the store to deliver to (default: the run's own)")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds to wait for the store to answer")
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    for folder in args.folder:  # in order; the first that cannot be delivered ends the command
        try:
            run_id, n = tracking.sync(folder, args.tracking_uri, args.wait)
        except (ValueError, tracking.TrackingUnavailable) as e:
            die("uavexp-sync", one_line(e))
        print(f"run {run_id}: {n} kept records delivered")
