"""The task selector: whether each UAV heads for the target or for the charging station first.

Two selectors (docs/model.md, 'Task selector'):

* eq. (9), with Euclidean or Manhattan distances: the target iff
  d_b(b_u) > d_t·(1 + δ·[target not in line of sight]) + d_CS, re-evaluated
  every step; with the latch, charge -> target only after charging.
* the planner (``metric="planner"``): at the episode's start the shortest
  lattice paths decide (:func:`plan_task`); during the
  flight it switches to the charging station only when the target is out of
  reach on the battery left (the L1 bound), and back to the target after
  charging.
* reach (``metric="reach"``): the planner's decision without the map. At the
  start, the target iff an axis-aligned path to it fits in the battery: its L1
  distance with each metre of climb counted at the energy of a climbing move,
  ``margin`` longer; in flight, as the planner. It reads the UAV's and the
  target's positions and the battery, nothing of the boxes.

:class:`TaskSelector` works on arrays of the worlds asked about; the task flags
are state of :class:`~uavexp.sim.core.BatchSim`, which calls
:meth:`TaskSelector.start` at a reset and :meth:`TaskSelector.update` in step 7
of its step.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import EnergyConfig, SelectorConfig, WorldConfig
    >>> from uavexp.sim.energy import EnergyModel
    >>> energy = EnergyModel.from_config(EnergyConfig(), speed_mps=10.0)  # a full battery flies 3000 m
    >>> selector = TaskSelector(SelectorConfig(), WorldConfig(), energy)
    >>> pos, target, cs = np.array([[500.0, 500, 50]]), np.array([[900.0, 500, 50]]), np.array([[100.0, 500, 50]])
    >>> no_boxes = np.zeros((5, 0, 1))
    >>> [bool(selector.start(pos, target, cs, no_boxes, energy.capacity_j * np.array([b]))[0]) for b in (0.25, 0.27)]
    [False, True]
"""

from __future__ import annotations

from typing import cast

import numpy as np

from uavexp.sim.config import SelectorConfig, WorldConfig
from uavexp.sim.energy import EnergyModel
from uavexp.sim.geometry import segment_hits_boxes
from uavexp.sim.planner import UNREACHED, Grid


def _norm(v: np.ndarray) -> np.ndarray:
    """Row norms of (B, 3); cheaper than np.linalg.norm at small B."""
    return np.sqrt(np.einsum("ij,ij->i", v, v))


class TaskSelector:
    """The task decision of B' worlds: True (the target) or False (the charging station first).

    Every method takes per-world arrays of the same worlds: positions, targets
    and stations (B', 3), boxes in the (5, N, B') column layout of
    :mod:`uavexp.sim.geometry`, batteries (B',) in joules.

    :param config: the selector config (metric, δ, latch, the planner's margin).
    :param world: the world config (the planner's lattice, the goal radius, the stride).
    :param energy: the energy model (range of a joule, energy of a move).
    """

    def __init__(self, config: SelectorConfig, world: WorldConfig, energy: EnergyModel) -> None:
        self.config = config
        self.world = world
        self.energy = energy
        self.planner = config.metric == "planner"
        self.manhattan = config.metric == "manhattan"
        self.reach = config.metric == "reach"
        # A metre of climb costs (P(V̄) + W·V̄)/P(V̄) metres of level flight (the UP action's energy).
        self.climb_factor = (energy.move_power_w + energy.climb_extra_w) / energy.move_power_w
        self.range_per_joule = float(energy.reachable_distance_m(1.0))

    def rule(
        self,
        pos: np.ndarray,
        target: np.ndarray,
        cs: np.ndarray,
        cols: np.ndarray,
        battery_j: np.ndarray,
        d_t: np.ndarray | None = None,
        d_cs: np.ndarray | None = None,
        blocked: np.ndarray | None = None,
    ) -> np.ndarray:
        """Eq. (9): True (target) iff d_b(b_u) > d_t·(1 + δ·[target not in LOS]) + d_CS.

        ``d_t``, ``d_cs`` (Euclidean) and ``blocked`` (no line of sight) are
        passed in when the caller has computed them already.
        """
        if self.manhattan:
            d_t = np.abs(target - pos).sum(axis=1)
            d_cs = np.abs(cs - pos).sum(axis=1)
        else:
            if d_t is None:
                d_t = _norm(target - pos)
            if d_cs is None:
                d_cs = _norm(cs - pos)
        if blocked is None:
            # numpy's stubs type .any(axis=0) as bool | array; on the (N, B) hits it is the (B,) array.
            blocked = cast(np.ndarray, segment_hits_boxes(pos, target, cols).any(axis=0))
        need = d_t * (1.0 + self.config.delta * blocked) + d_cs
        return battery_j * self.range_per_joule > need

    def plan(
        self, pos: np.ndarray, target: np.ndarray, cs: np.ndarray, cols: np.ndarray, battery_j: np.ndarray
    ) -> np.ndarray:
        """The planner's decision at the episode's start (:func:`plan_task`), per world."""
        moves = battery_j / self.energy.move_energy_j
        margin = self.config.margin
        return np.array(
            [
                plan_task(pos[k], target[k], cs[k], cols[:, :, k : k + 1], self.world, m, margin)
                for k, m in enumerate(moves)
            ],
            dtype=bool,
        )

    def reaches(
        self, pos: np.ndarray, target: np.ndarray, battery_j: np.ndarray, wind: np.ndarray | None = None
    ) -> np.ndarray:
        """``reach``'s decision at the start: True (target) iff the L1 path to it, climbs counted at their
        energy and ``margin`` longer, fits in the range of the battery. No boxes: it reads no map. With
        ``selector.wind_aware``, each axis's leg costs its moves' energy in the worlds' steady ``wind`` (B', 3).

        Example:
            >>> import dataclasses
            >>> from uavexp.sim import make_config
            >>> from uavexp.sim.energy import EnergyModel
            >>> cfg = make_config(selector="reach")
            >>> energy = EnergyModel.from_config(cfg.energy, speed_mps=cfg.world.stride_m)
            >>> windy = TaskSelector(dataclasses.replace(cfg.selector, wind_aware=True), cfg.world, energy)
            >>> pos, target = np.zeros((2, 3)), np.array([[2000.0, 0, 0], [2000.0, 0, 0]])
            >>> headwind = np.array([[0.0, 0, 0], [-8.0, 0, 0]])
            >>> windy.reaches(pos, target, np.full(2, 0.7 * energy.capacity_j), headwind).tolist()
            [True, False]
        """
        d = target - pos
        if self.config.wind_aware and wind is not None:
            legs = np.abs(d) / self.world.stride_m  # moves along each axis, each toward the target
            joules = sum(
                legs[:, k]
                * self.energy.step_energy_j(wind, np.eye(3)[k] * np.sign(d[:, k, None]), (k == 2) & (d[:, 2] > 0))
                for k in range(3)
            )
            return battery_j > joules * (1.0 + self.config.margin)
        level = np.abs(d[:, 0]) + np.abs(d[:, 1]) + np.where(d[:, 2] < 0, -d[:, 2], 0.0)
        need = (level + np.maximum(d[:, 2], 0.0) * self.climb_factor) * (1.0 + self.config.margin)
        return battery_j * self.range_per_joule > need

    def choose_station(self, pos: np.ndarray, stations: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Which of each world's stations (B', K, 3) is the charge goal: the nearest by the selector's metric.

        Euclidean for eq. (9) with Euclidean distances, L1 for ``manhattan`` and ``reach`` (neither reads the
        map), the fewest lattice moves for the planner (:meth:`~uavexp.sim.planner.Grid.search`, which reads
        the map; a station no path reaches counts as infinitely far). Ties go to the lower index.
        """
        off = stations - pos[:, None, :]
        if self.planner:
            r = self.world.goal_radius_m
            best = np.empty(len(pos), dtype=np.int64)
            for k in range(len(pos)):
                grid = Grid(pos[k], cols[:, :, k : k + 1], self.world)
                moves = np.array(grid.search([grid.goal_nodes(c, r) for c in stations[k]]), dtype=float)
                moves[moves == UNREACHED] = np.inf
                euclid = np.sqrt(np.einsum("kj,kj->k", off[k], off[k]))
                # Unreachable everywhere: the nearest in a straight line.
                best[k] = int(np.argmin(moves)) if np.isfinite(moves).any() else int(np.argmin(euclid))
            return best
        if self.manhattan or self.reach:
            return np.abs(off).sum(axis=2).argmin(axis=1)
        return np.einsum("bkj,bkj->bk", off, off).argmin(axis=1)

    def replans_to_charge(
        self,
        heading: np.ndarray,
        pos: np.ndarray,
        target: np.ndarray,
        cs: np.ndarray,
        cols: np.ndarray,
        battery_j: np.ndarray,
    ) -> np.ndarray:
        """``selector.replan``: the worlds of ``heading`` (B',) bool whose planner's decision on the battery left
        and the boxes as they are now (:meth:`plan`) is the charging station. No search runs where the path over
        the top fits (:func:`over_the_top_fits`, :func:`plan_task`'s first test, here on all worlds at once)."""
        out = np.zeros(len(pos), dtype=bool)
        moves = battery_j / self.energy.move_energy_j
        fits = over_the_top_fits(pos, target, cols, self.world, moves, self.config.margin)
        tight = np.flatnonzero(heading & ~fits)
        if len(tight):
            out[tight] = ~self.plan(pos[tight], target[tight], cs[tight], cols[:, :, tight], battery_j[tight])
        return out

    def out_of_reach(self, pos: np.ndarray, target: np.ndarray, battery_j: np.ndarray) -> np.ndarray:
        """Worlds whose target no path can reach on the battery left (the L1 bound)."""
        lb = moves_lower_bound(pos, target, self.world.goal_radius_m, self.world.stride_m)
        return battery_j <= (lb - 1.0) * self.energy.move_energy_j

    def start(
        self,
        pos: np.ndarray,
        target: np.ndarray,
        cs: np.ndarray,
        cols: np.ndarray,
        battery_j: np.ndarray,
        wind: np.ndarray | None = None,
    ) -> np.ndarray:
        """The task at an episode's start: the planner's decision, reach's (in ``wind``, (B', 3), where
        ``selector.wind_aware``), or eq. (9)."""
        if self.planner:
            return self.plan(pos, target, cs, cols, battery_j)
        if self.reach:
            return self.reaches(pos, target, battery_j, wind)
        return self.rule(pos, target, cs, cols, battery_j)

    def update(
        self,
        task_before: np.ndarray,
        charging: np.ndarray,
        pos: np.ndarray,
        target: np.ndarray,
        cs: np.ndarray,
        cols: np.ndarray,
        battery_j: np.ndarray,
        d_t: np.ndarray,
        d_cs: np.ndarray,
        blocked: np.ndarray | None,
    ) -> np.ndarray:
        """The task after a step, with its latch: charge -> target only after charging.

        :param task_before: (B',) the task before the step; ``charging``: (B',) charging this step.
        :param pos: (B', 3) the positions after the move; ``d_t``, ``d_cs``: their Euclidean distances to
            the target and the station; ``blocked``: whether the target is out of line of sight (None:
            computed here; the planner does not need it).
        """
        if self.planner or self.reach:
            lost = self.out_of_reach(pos, target, battery_j)
            if self.config.replan:
                lost |= self.replans_to_charge(task_before & ~lost & ~charging, pos, target, cs, cols, battery_j)
            return charging | (task_before & ~lost)
        rule = self.rule(pos, target, cs, cols, battery_j, d_t, d_cs, blocked)
        return (rule & (task_before | charging)) if self.config.latch else rule


def moves_lower_bound(pos: np.ndarray, goal: np.ndarray, radius: float, stride: float) -> np.ndarray:
    """Fewest moves any policy needs from ``pos`` (B, 3) into the ball around ``goal``: an L1 bound.

    A move covers at most one stride along one axis, and the ball reaches at
    most ``radius·√3`` closer in L1 distance.
    """
    l1 = np.abs(goal - pos).sum(axis=-1)
    return np.maximum(np.ceil((l1 - radius * np.sqrt(3.0)) / stride - 1e-9), 0.0)


def over_the_top_moves(pos: np.ndarray, goal: np.ndarray, world: WorldConfig) -> np.ndarray:
    """Moves of the path up to the ceiling, across at the ceiling and down onto the goal, from each ``pos`` to
    its ``goal`` (..., 3).

    At exactly roof height the UAV flies over a box, so when no box is taller
    than ``h_max`` this path touches none (up and down in the clear columns of
    the start and the goal): an upper bound that needs no search.
    """
    s = world.stride_m
    up = np.ceil((world.h_max_m - pos[..., 2]) / s - 1e-9)
    across = np.ceil(np.abs(goal[..., 0] - pos[..., 0]) / s - 1e-9) + np.ceil(
        np.abs(goal[..., 1] - pos[..., 1]) / s - 1e-9
    )
    down = np.ceil(np.maximum(world.h_max_m - goal[..., 2] - world.goal_radius_m, 0.0) / s - 1e-9)
    return np.asarray(up + across + down)


def over_the_top_fits(
    pos: np.ndarray, goal: np.ndarray, cols: np.ndarray, world: WorldConfig, battery_moves: np.ndarray, margin: float
) -> np.ndarray:
    """Per world (B',): whether the path over the top (:func:`over_the_top_moves`), ``margin`` longer, fits in
    ``battery_moves`` (n moves with n·(1 + margin) − 1 < battery_moves), where no box of ``cols`` (5, N, B') is
    above the ceiling (else that path may touch one): the planner's decision without a search."""
    clear = (cols[4] <= world.h_max_m).all(axis=0)
    return clear & (over_the_top_moves(pos, goal, world) * (1.0 + margin) - 1.0 < battery_moves)


def plan_task(
    pos: np.ndarray,
    target: np.ndarray,
    cs: np.ndarray,
    cols: np.ndarray,
    world: WorldConfig,
    battery_moves: float,
    margin: float,
    shortcut: bool = True,
) -> bool:
    """The planner's task decision: True (target) or False (charging station first).

    Go to the target when its shortest lattice path, lengthened by ``margin``,
    fits in the battery; else to the charging station when that path (with the
    margin) fits; else to whichever of the two fits without the margin, the
    target first (also when neither fits). ``battery_moves`` is the battery over
    one move's energy. When even the over-the-top path fits with the margin, no
    search runs; nor does one where a path of straight legs fits
    (:meth:`Grid.straight_path_fits`, unless ``shortcut`` is False: the
    decision is the same either way, only slower without).
    """

    def longest(m: float) -> int:
        """The most moves that fit in the battery with margin ``m``: n·(1 + m) − 1 < battery_moves."""
        n = int(np.floor((battery_moves + 1.0) / (1.0 + m)))
        while n > 0 and n * (1.0 + m) - 1.0 >= battery_moves:  # the same float test as the feasibility check
            n -= 1
        while (n + 1) * (1.0 + m) - 1.0 < battery_moves:
            n += 1
        return n

    if over_the_top_fits(pos, target, cols, world, np.asarray(battery_moves), margin)[0]:
        return True
    r = world.goal_radius_m
    grid: Grid | None = None
    # Cheapest first: each search stops at the first goal node or at the longest path that would fit,
    # and none runs where the L1 bound already says the path cannot fit.
    for goal, go_to_target, m in ((target, True, margin), (cs, False, margin), (target, True, 0.0), (cs, False, 0.0)):
        limit = longest(m)
        if moves_lower_bound(pos, goal, r, world.stride_m) > limit:
            continue
        grid = grid or Grid(pos, cols, world)
        goals = grid.goal_nodes(goal, r)
        if (shortcut and grid.straight_path_fits(goals, limit)) or grid.search([goals], limit=limit)[0] != UNREACHED:
            return go_to_target
    return True
