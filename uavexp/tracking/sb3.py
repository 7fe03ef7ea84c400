"""Stable-Baselines3's logger into MLflow: every numeric value SB3 records becomes a metric of a job's run.

Example:
    >>> import tempfile
    >>> from uavexp.tracking import connect, get_run, open_run
    >>> store = connect(f"sqlite:///{tempfile.mkdtemp()}/mlflow.db")
    >>> run = open_run(store, "demo", "sb3", "train")
    >>> out = MLflowOutputFormat(run, keep=("rollout/ep_rew_mean",))
    >>> out.write({"rollout/ep_rew_mean": 1.5, "time/fps": 900, "train/note": "text"}, {}, step=64)
    >>> out.history
    {'rollout/ep_rew_mean': [(64, 1.5)]}
    >>> sorted(get_run(store, run.end()).metrics)
    ['rollout/ep_rew_mean', 'time/fps']
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.logger import KVWriter

if TYPE_CHECKING:
    from uavexp.tracking.runs import RunLogger


class MLflowOutputFormat(KVWriter):
    """An SB3 logger output that sends every numeric value to the job's run ``run``.

    It also keeps the history of ``keep`` keys (for the training-curve figures).
    """

    def __init__(self, run: RunLogger, keep: tuple[str, ...] = ("rollout/ep_rew_mean", "rollout/ep_len_mean")) -> None:
        self.run = run
        self.keep = keep
        self.history: dict[str, list[tuple[int, float]]] = {k: [] for k in keep}

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        metrics = {}
        for key, value in key_values.items():
            excluded = key_excluded.get(key) or ()
            if isinstance(value, np.generic):
                value = value.item()
            if "mlflow" in excluded or isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            metrics[key] = float(value)
            if key in self.history:
                self.history[key].append((step, float(value)))
        if metrics:
            self.run.log_metrics(metrics, step=step)

    def close(self) -> None:
        pass
