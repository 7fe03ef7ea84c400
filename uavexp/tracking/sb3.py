"""Stable-Baselines3's logger into MLflow: every numeric value SB3 records becomes a metric of the active run.

Example:
    >>> out = MLflowOutputFormat(keep=("rollout/ep_rew_mean",))
    >>> out.history
    {'rollout/ep_rew_mean': []}
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.logger import KVWriter

from uavexp.tracking.runs import log_metrics


class MLflowOutputFormat(KVWriter):
    """An SB3 logger output that sends every numeric value to the active MLflow run.

    It also keeps the history of ``keep`` keys (for the training-curve figures).
    """

    def __init__(self, keep: tuple[str, ...] = ("rollout/ep_rew_mean", "rollout/ep_len_mean")) -> None:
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
            log_metrics(metrics, step=step)

    def close(self) -> None:
        pass
