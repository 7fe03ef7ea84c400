"""Helpers for the runner tests: run the console scripts as real subprocesses on a temporary SQLite store."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from mlflow.tracking import MlflowClient

BIN = Path(sys.executable).parent
#: A tiny but complete job: a few thousand steps, a small evaluation, one trajectory figure.
QUICK = ["train=quick", "eval=quick", "eval.episodes=12", "eval.trajectories=2", "train.n_envs=4"]


def env() -> dict[str, str]:
    e = dict(os.environ)
    e.pop("HYDRA_FULL_ERROR", None)
    e["PYTHONUNBUFFERED"] = "1"
    return e


def run_cli(script: str, args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN / script), *args], cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout
    )


def uri_of(tmp: Path) -> str:
    return f"sqlite:///{tmp / 'mlflow.db'}"


def runs_of(uri: str, experiment: str = "uavexp") -> list:
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(experiment)
    return [] if exp is None else client.search_runs([exp.experiment_id])


def artifact_paths(client: MlflowClient, run_id: str, path: str = "") -> set[str]:
    out = set()
    for f in client.list_artifacts(run_id, path):
        if f.is_dir:
            out |= artifact_paths(client, run_id, f.path)
        else:
            out.add(f.path)
    return out
