"""The reward as a weighted sum of named terms.

Terms (weight w, all distances in metres, d_goal towards the goal of the task
the action was taken under):

- ``distance``: −w·d_goal(s') while flying (eq. 10's −λ·d_t or −λ·d_CS).
- ``proximity``: w·Σ_i (s_i − r_FOV) while flying (eq. 10's sensor term, ≤ 0).
- ``collision``: −w on a collision step, which gets no flying terms (eq. 10's −R_C).
- ``success``: +w on reaching the target.
- ``progress``: w·(γ·Φ(s') − Φ(s)) while flying, Φ = −d_goal (potential-based shaping).
- ``empty_battery``: −w when the episode ends with an empty battery.
- ``step``: −w on every step.
- ``charge``: +w on arriving at the charging station while the task was to charge.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import RewardConfig
    >>> fn = RewardFunction(RewardConfig.preset("paper"))
    >>> events = StepEvents(d_goal_before=np.array([410.0]), d_goal_after=np.array([400.0]),
    ...     sensors_m=np.full((1, 16), 100.0), r_fov_m=100.0, collided=np.array([False]),
    ...     success=np.array([False]), low_battery=np.array([False]))
    >>> float(fn(events)[0])  # -400/40 + 0
    -10.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavexp.sim.config import RewardConfig


@dataclass
class StepEvents:
    """What happened in one batched step, as the reward needs it."""

    d_goal_before: np.ndarray
    d_goal_after: np.ndarray
    sensors_m: np.ndarray
    r_fov_m: float
    collided: np.ndarray
    success: np.ndarray
    low_battery: np.ndarray
    #: Arrived within the goal radius of the charging station while the task was to charge.
    charged: np.ndarray | None = None


class RewardFunction:
    """Evaluates the configured weighted terms on a batch of :class:`StepEvents`."""

    def __init__(self, cfg: RewardConfig) -> None:
        self.weights = {k: v for k, v in cfg.terms.items() if v != 0.0}
        self.gamma = cfg.progress_gamma

    @property
    def needs_sensors(self) -> bool:
        return "proximity" in self.weights

    def __call__(self, ev: StepEvents) -> np.ndarray:
        w = self.weights
        after = np.asarray(ev.d_goal_after)
        flying = np.zeros(after.shape, after.dtype)  # np.zeros_like's value, without its Python wrapper's cost
        if "distance" in w:
            flying -= w["distance"] * ev.d_goal_after
        if "proximity" in w:
            flying += w["proximity"] * (ev.sensors_m - ev.r_fov_m).sum(axis=1)
        if "progress" in w:
            flying += w["progress"] * (ev.d_goal_before - self.gamma * ev.d_goal_after)
        r = np.where(ev.collided, -w.get("collision", 0.0), flying)
        if "success" in w:
            r += w["success"] * ev.success
        if "empty_battery" in w:
            r -= w["empty_battery"] * ev.low_battery
        if "step" in w:
            r -= w["step"]
        if "charge" in w and ev.charged is not None:
            r += w["charge"] * ev.charged
        return r
