"""A flight: one episode's world and its per-step trace, what the trajectory figures and the replays draw.

The experiment flies it (:func:`uavexp.experiment.evaluate.fly_episodes`, in the evaluation's own episode loop);
:mod:`uavexp.report.figures` and :mod:`uavexp.report.replays` draw it. numpy only: importing it draws nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavexp.sim.core import BatchSim


@dataclass
class Flight:
    """One episode flown alone: the world (``sim``, world 0, in its final state) and its per-step trace.

    ``path`` is (T + 1, 3) positions, ``battery`` (T + 1,) fractions and ``task_target`` (T + 1,) the task
    flag (True: target, False: charge), from the start to the end of a T-step episode.
    """

    sim: BatchSim
    n_obstacles: int
    seed: int
    path: np.ndarray
    battery: np.ndarray
    task_target: np.ndarray
    outcome: str

    @property
    def steps(self) -> int:
        return len(self.path) - 1

    @property
    def title(self) -> str:
        return f"{self.n_obstacles} obstacles, seed {self.seed}: {self.outcome}, {self.steps} steps"
