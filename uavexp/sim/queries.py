"""What planners and masked policies ask of the simulation's state, without stepping it.

:class:`SimQueries` is a part of :class:`uavexp.sim.core.BatchSim`: how a world's episode began (its
scenario) and what it is now, the energy of each of its actions, whether its boxes move, which moves would
touch a box from where each UAV is (the action masks of MaskablePPO), and where a move would end. The oracle
(:mod:`uavexp.agents.oracle`) asks them to plan and to replan around moving boxes.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import make_config
    >>> from uavexp.sim.core import BatchSim
    >>> sim = BatchSim(make_config(n_obstacles=0), 2)
    >>> _ = sim.reset_worlds([0, 1], rngs=[np.random.default_rng(i) for i in range(2)])
    >>> sim.action_masks().all(), sim.moving
    (np.True_, False)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import cast

import numpy as np

from uavexp.sim.config import SimConfig
from uavexp.sim.energy import EnergyModel
from uavexp.sim.geometry import PAD_HEIGHT, segment_hits_boxes
from uavexp.sim.world import Scenario

#: The hover action (``uavexp.sim.core.HOVER``): always allowed by the masks.
_HOVER = 6


class SimQueries:
    """Queries on the state of B worlds (the attributes are :class:`~uavexp.sim.core.BatchSim`'s)."""

    config: SimConfig
    num_worlds: int
    pos: np.ndarray
    target: np.ndarray
    stations: np.ndarray
    battery_j: np.ndarray
    wind: np.ndarray
    boxes: np.ndarray
    box_vel: np.ndarray
    energy: EnergyModel
    low: np.ndarray
    high: np.ndarray
    _moves: np.ndarray
    _drain: np.ndarray
    _drains: np.ndarray
    _windy: bool
    _moving: bool
    _touch: np.ndarray
    _touch_pos: np.ndarray
    _touch_boxes: np.ndarray | None
    initial: list[Scenario | None]
    initial_battery: np.ndarray

    @property
    def moving(self) -> bool:
        """Whether any box of any world has moved or may move (a world was reset with box velocities)."""
        return self._moving

    def action_energies_j(self, i: int) -> np.ndarray:
        """World ``i``'s energy of each action (A,) in joules: the windless table, or its wind's."""
        return (self._drains[i] if self._windy else self._drain).copy()

    def blocked_actions(self) -> np.ndarray:
        """(B, A) whether each action's segment from where each UAV is would touch a box now: the lookahead's
        box-touch bits where the observation computed them for these positions and boxes, else the same test.
        MaskablePPO's mask is its negation (:meth:`uavexp.envs.sb3.UAVNavVecEnv.action_masks`)."""
        if self._touch_boxes is self.boxes and (self._touch_pos == self.pos).all():
            return self._touch.copy()
        ends = self._every_move_end()
        return cast(np.ndarray, segment_hits_boxes(self.pos, ends, self.boxes).any(axis=0)).T.copy()

    def _every_move_end(self) -> np.ndarray:
        """(A, B, 3) where each action would end from where each UAV is, clipped to the airspace."""
        return np.minimum(np.maximum(self.pos[None] + self._moves[:, None, :], self.low), self.high)

    def action_masks(self) -> np.ndarray:
        """(B, A) the actions allowed now. Without a margin (the world's ``mask_margin_m``, 0): the moves that
        touch no box, and hover, so that every world has one. With one: the actions, hover included, that pass
        no nearer to a box than the margin, so that a box moving up to the margin per step can reach none of
        them (with ``mask_margin_moving_only``, to a box that moves); a world where none is clear falls back to
        the first rule."""
        exact = ~self.blocked_actions()
        exact[:, _HOVER] = True
        margin = self.config.world.mask_margin_m
        if margin <= 0:
            return exact
        if self.config.world.mask_margin_moving_only:  # (N, B): 0 around a box at rest
            margin = margin * (self.box_vel != 0).any(axis=0)
        inflated = self.boxes.copy()  # (5, N, B): x0, y0, x1, y1, height
        inflated[:2] -= margin
        inflated[2:4] += margin
        ends = self._every_move_end()
        # The segment's second half: a UAV within the margin of a box now may still move away from it.
        mids = (self.pos[None] + ends) / 2
        a, b = len(ends), self.num_worlds
        near = segment_hits_boxes(mids.reshape(-1, 3), ends.reshape(-1, 3), np.tile(inflated, (1, 1, a)))
        clear = exact & ~near.any(axis=0).reshape(a, b).T
        cornered = ~clear.any(axis=1)
        clear[cornered] = exact[cornered]
        return clear

    def move_hits(
        self, actions: np.ndarray, boxes: np.ndarray, worlds: Sequence[int] | np.ndarray | None = None
    ) -> np.ndarray:
        """Whether each action of worlds ``worlds`` (default: all, in order) would touch one of ``boxes``
        (5, N, B): the step's collision test from where each UAV is now, for boxes given by the caller."""
        sel = np.arange(self.num_worlds) if worlds is None else np.asarray(worlds, dtype=np.int64)
        ends = self.move_ends(actions, sel)
        return cast(np.ndarray, segment_hits_boxes(self.pos[sel], ends, boxes[:, :, sel]).any(axis=0))

    def move_ends(self, actions: np.ndarray, worlds: Sequence[int] | np.ndarray) -> np.ndarray:
        """Where each action of worlds ``worlds`` would take its UAV from where it is now (clipped to the airspace)."""
        old = self.pos[np.asarray(worlds, dtype=np.int64)]
        return np.minimum(np.maximum(old + self._moves[np.asarray(actions, dtype=np.int64)], self.low), self.high)

    def initial_scenario(self, i: int) -> Scenario:
        """World ``i``'s episode as it began, its drawn battery included: resetting to it replays the episode."""
        scenario = self.initial[i]
        if scenario is None:
            raise ValueError(f"world {i} has not been reset")
        return dataclasses.replace(scenario, battery=float(self.initial_battery[i]))

    def scenario(self, i: int) -> Scenario:
        """The current world ``i`` as a :class:`Scenario` (battery, position and boxes as they are now; the
        gusts as drawn from the episode's first step)."""
        real = self.boxes[4, :, i] > PAD_HEIGHT
        boxes = self.boxes[:, :, i].T[real]
        obstacles = boxes.copy()
        obstacles[:, 2] = boxes[:, 2] - boxes[:, 0]
        obstacles[:, 3] = boxes[:, 3] - boxes[:, 1]
        initial = self.initial[i]
        k = 1 if initial is None else len(initial.charging_stations)
        return Scenario(
            obstacles=obstacles,
            start=self.pos[i].copy(),
            target=self.target[i].copy(),
            charging_stations=self.stations[i, :k].copy(),
            battery=float(self.battery_j[i] / self.energy.capacity_j),
            wind=self.wind[i].copy(),
            obstacle_velocities=self.box_vel[:, :, i].T[real].copy(),
            wind_gusts=None if initial is None else initial.wind_gusts,
        )
