"""A Python API for notebooks: compose a config, train, evaluate; the episode records come back as a DataFrame.

:func:`train` and :func:`evaluate` run the very jobs of ``uavexp-train`` and
``uavexp-eval`` (:mod:`uavexp.cli`): one MLflow run each, in the store of
``tracking.uri``, with the same params, tags, metrics and artifacts. The config
is composed by :mod:`uavexp.cli` (Hydra's compose API) from the configs the
package ships (``uavexp.conf``), so this works from an installed package as
from a checkout.

Overrides are the command line's, as a list (``["reward=paper",
"train.timesteps=50000"]``); keyword arguments are more of them (``seed=1``,
``policy="heuristic"``; dotted keys through ``**{"eval.episodes": 100}``). A bad
override, type or value raises ValueError naming the key, before anything runs.
Outputs go to ``hydra.run.dir`` below the working directory, as with the CLI,
or to ``out_dir=``.

Example:
    >>> from uavexp import api
    >>> cfg = api.config(["world=urban10", "reward=paper"], seed=3)
    >>> cfg.world.n_obstacles, cfg.seed, cfg.algo.name
    (10, 3, 'ppo')
    >>> api.config(["train.timesteps=0"])
    Traceback (most recent call last):
    ...
    ValueError: invalid train.timesteps=0: must be an integer >= 1

    In a notebook::

        df = api.train(["train.timesteps=50000"], seed=1)  # the final evaluation, one row per episode
        df.attrs["run_id"], df.attrs["model"]
        df.groupby("obstacles")["outcome"].value_counts(normalize=True)
        base = api.evaluate(policy="heuristic", **{"eval.episodes": 200})
        again = api.evaluate(run=df.attrs["run_id"])
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig, open_dict, read_write

from uavexp import cli, tracking
from uavexp.cli.jobs import Job, JobRun
from uavexp.config import ExperimentConfig, to_typed
from uavexp.runtime import importing_main

__all__ = ["compose", "config", "evaluate", "overrides_of", "train"]

_PLAIN = re.compile(r"[\w./:@+\-]+")


def _value(value: Any) -> str:
    """A Python value in Hydra's override syntax."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_value(v) for v in value) + "]"
    if isinstance(value, (str, Path)):
        text = str(value)
        if _PLAIN.fullmatch(text):
            return text
        return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"
    raise ValueError(f"invalid override value {value!r}: give a number, string, bool, None or a list of them")


def overrides_of(overrides: Sequence[str] | None = None, **kw: Any) -> list[str]:
    """The command-line overrides of ``overrides`` and keyword overrides.

    >>> overrides_of(["reward=paper"], seed=1, policy="heuristic", **{"eval.obstacles": [0, 5]})
    ['reward=paper', 'seed=1', 'policy=heuristic', 'eval.obstacles=[0,5]']
    """
    if isinstance(overrides, str):
        raise ValueError(f"invalid overrides={overrides!r}: give a list of strings such as ['seed=1']")
    out = [str(o) for o in overrides or []]
    out += [f"{key}={_value(value)}" for key, value in kw.items()]
    return out


def compose(overrides: Sequence[str] | None = None, **kw: Any) -> DictConfig:
    """The job's config (without Hydra's own node), composed with Hydra's compose API and checked.

    Raises ValueError naming the key of a bad override, type or value.
    """
    full = cli.compose_checked(overrides_of(overrides, **kw), return_hydra_config=True)
    with read_write(full), open_dict(full):
        del full["hydra"]
    return full


def config(overrides: Sequence[str] | None = None, **kw: Any) -> ExperimentConfig:
    """The job's config as the checked dataclasses of :mod:`uavexp.config`."""
    return to_typed(compose(overrides, **kw))


def _run(
    job: Callable[[DictConfig, Job, JobRun], cli.JobResult], overrides: list[str], out_dir: str | Path | None
) -> pd.DataFrame:
    if importing_main():
        raise RuntimeError(
            "a uavexp job was started while a worker process imported the script that starts it: put the "
            "script's calls under `if __name__ == \"__main__\":` (the evaluation's worker processes import the "
            "script again, as every forkserver or spawn worker does)"
        )
    full = cli.compose_checked(overrides, return_hydra_config=True)
    active = tracking.fluent_run_id()  # the user's own MLflow run (mlflow.start_run()), if any
    if active is not None:
        raise RuntimeError(f"an MLflow run ({active}) is active; end it first with mlflow.end_run()")
    context, task = Job.from_config(full, out_dir)  # the job's context as the command line's, without Hydra's
    run = JobRun()  # the job's run once it starts, ended here if the job fails
    try:
        result = job(task, context, run)
    except KeyboardInterrupt:
        run.end("KILLED")  # a train job's checkpoint is kept: continue with resume=<run id>
        raise
    except tracking.TrackingUnavailable:
        run.abandon("FAILED")  # the store is away: the end waits in the spool, for uavexp-sync
        raise
    except BaseException:
        run.end("FAILED")
        raise
    # round_trip: the floats as written (pandas 2's default parser can differ in the last bit)
    records = pd.read_csv(result.out_dir / "eval" / "episodes.csv", float_precision="round_trip")
    records.attrs.update(
        run_id=result.run_id,
        tracking_uri=result.tracking_uri,
        out_dir=str(result.out_dir),
    )
    return records


def train(overrides: Sequence[str] | None = None, *, out_dir: str | Path | None = None, **kw: Any) -> pd.DataFrame:
    """Run the job of ``uavexp-train``: train, evaluate and log one MLflow run.

    Returns the final evaluation's episode records (one row per episode, as the
    run's ``eval/episodes.csv``), with ``attrs`` ``run_id``, ``tracking_uri``,
    ``out_dir`` and ``model`` (the saved model zip). ``resume=<run id>``
    continues a run from its last checkpoint, as on the command line.
    """
    records = _run(cli.run_train_job, overrides_of(overrides, **kw), out_dir)
    records.attrs["model"] = str(Path(records.attrs["out_dir"]) / "model.zip")
    return records


def evaluate(overrides: Sequence[str] | None = None, *, out_dir: str | Path | None = None, **kw: Any) -> pd.DataFrame:
    """Run the job of ``uavexp-eval`` on ``model=PATH.zip``, ``run=<MLflow run id>`` or ``policy=NAME``.

    Returns the episode records (one row per episode), with ``attrs`` ``run_id``
    (the evaluation's own MLflow run), ``tracking_uri`` and ``out_dir``.
    """
    return _run(cli.run_eval_job, overrides_of(overrides, **kw), out_dir)
