"""The oracle: a planner that knows the map, giving the ceiling of what is feasible.

It plans with :mod:`uavexp.sim.planner` over the UAV's own move lattice (the
start plus multiples of the 10 m stride along each axis, inside the airspace),
using the simulator's own box tests, so flying over what is low enough comes
for free. Without wind every move costs the same energy P(V̄)·Δt, so the fewest
moves (breadth-first search) is also the least energy; with wind each axis
direction has its own energy and Dijkstra minimises the energy. The charge
decision is taken from the planned paths' energy: fly straight to the target
when the battery lasts, else to the charging station (of several, the one with
the cheapest detour) first and on with a full battery. On static boxes an
episode the oracle cannot complete is infeasible for any policy that moves on
this lattice; on moving boxes it replans on their known motion
(:class:`OraclePolicy`), which is no such bound, and in gusts it plans with the
episode's steady wind (the gusts are not known in advance), no bound either.

Example:
    >>> import numpy as np
    >>> from uavexp.sim import BatchSim, make_config, parse_scenario
    >>> cfg = make_config(n_obstacles=0)
    >>> sim = BatchSim(cfg, 1)
    >>> s = parse_scenario({"start": [100, 100, 50], "target": [300, 100, 50], "charging_station": [900, 900, 50],
    ...                     "obstacles": [[190, 0, 20, 1000, 150]], "battery": 1.0}, cfg.world)
    >>> _ = sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[s])
    >>> plan = plan_episode(sim, 0)
    >>> plan.feasible, plan.charge_first, len(plan.actions)  # up 10 strides, over the wall, down again
    (True, False, 39)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavexp.sim.core import HOVER, BatchSim
from uavexp.sim.geometry import move_boxes, points_in_boxes
from uavexp.sim.planner import DIRECTIONS, UNREACHED, Grid


@dataclass
class Plan:
    """A planned episode: actions in order, whether it charges first, and whether it can succeed."""

    actions: list[int] = field(default_factory=list)
    feasible: bool = False
    charge_first: bool = False

    @property
    def moves(self) -> int:
        return len(self.actions)


def _leg(grid: Grid, dist: np.ndarray, start: int, costs: np.ndarray, uniform: bool) -> tuple[list[int], int] | None:
    """The moves down a distance field from ``start`` and the goal node reached; None where it is unreachable."""
    if uniform:
        return None if dist[start] == UNREACHED else grid.descend(start, dist)
    return grid.descend(start, dist, costs) if np.isfinite(dist[start]) else None


def _spent_before_last(moves: list[int], costs: np.ndarray, uniform: bool) -> float:
    """The energy drained before the last move: the battery must be above it for the path to succeed."""
    if uniform:
        return (len(moves) - 1) * float(costs[0])
    return float(costs[moves[:-1]].sum()) if moves else -float(costs.min())


def plan_episode(sim: BatchSim, i: int, boxes: np.ndarray | None = None) -> Plan:
    """Plan world ``i`` from its current state: direct if the battery lasts, else via the charging station
    whose detour costs least energy.

    ``boxes`` (5, N, 1) replaces the world's boxes (the replanning oracle plans on the boxes of the next step).
    Without wind every move costs the same energy and a breadth-first search finds the fewest moves; with
    wind the moves' energies differ and Dijkstra finds the least energy (:meth:`Grid.energy_distances`).
    """
    cols = sim.boxes[:, :, i : i + 1] if boxes is None else boxes
    grid = Grid(sim.pos[i], cols, sim.world)
    radius = sim.world.goal_radius_m
    # The move actions 0-5 are the planner's DIRECTIONS in the same order.
    costs = np.asarray(sim.action_energies_j(i)[: len(DIRECTIONS)], dtype=float)
    uniform = bool(np.all(costs == costs[0]))

    def field(goal: np.ndarray) -> np.ndarray:
        # Distances from the goal region outwards (the graph is reversed for Dijkstra); the path walks down them.
        nodes = grid.goal_nodes(goal, radius)
        return grid.distances(nodes) if uniform else grid.energy_distances(nodes, costs)

    start = grid.node_of(sim.pos[i])
    battery = sim.battery_j[i]
    to_target = field(sim.target[i])
    direct = _leg(grid, to_target, start, costs, uniform)
    if direct is not None and battery - _spent_before_last(direct[0], costs, uniform) > 0:
        return Plan(actions=direct[0], feasible=True)
    best: tuple[float, list[int]] | None = None
    for station in np.unique(sim.stations[i], axis=0):
        first = _leg(grid, field(station), start, costs, uniform)
        if first is None or not battery - _spent_before_last(first[0], costs, uniform) > 0:
            continue
        second = _leg(grid, to_target, first[1], costs, uniform)
        if second is not None and sim.energy.capacity_j - _spent_before_last(second[0], costs, uniform) > 0:
            path = first[0] + second[0]
            energy = float(costs[path].sum())
            if best is None or energy < best[0]:
                best = (energy, path)
    if best is not None:
        return Plan(actions=best[1], feasible=True, charge_first=True)
    if direct is not None:
        return Plan(actions=direct[0], feasible=False)
    return Plan(feasible=False)


class OraclePolicy:
    """Evaluation policy: plans each episode when it starts (needs the world, not only the observation).

    ``run_episodes`` calls :meth:`start` with the simulator and the slots that began an episode. Where boxes
    move, it checks each planned move against the boxes of the next step (their motion is known) and
    replans on those boxes when the move would touch one; a UAV with no safe planned move takes any move
    (hover first) that touches nothing. That oracle replans greedily on a frozen picture of the next step,
    so on moving boxes it is a strong baseline, not a ceiling.
    """

    needs_world = True

    def __init__(self) -> None:
        self.plans: dict[int, list[int]] = {}
        self.info: dict[int, Plan] = {}
        self.sim: BatchSim | None = None
        self.replans = 0

    def start(self, sim: BatchSim, slots: Any) -> None:
        self.sim = sim
        for i in slots:
            plan = plan_episode(sim, int(i))
            self.info[int(i)] = plan
            self.plans[int(i)] = list(reversed(plan.actions))

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        n = len(np.atleast_2d(obs))
        actions = np.full(n, HOVER)
        for i in range(n):
            queue = self.plans.get(i)
            if queue:
                actions[i] = queue[-1]
        sim = self.sim
        if sim is not None and sim.moving and sim.num_worlds == n:
            self._avoid(sim, actions)
        for i in range(n):
            queue = self.plans.get(i)
            if queue and actions[i] == queue[-1]:
                queue.pop()
        return actions, state

    def _avoid(self, sim: BatchSim, actions: np.ndarray) -> None:
        """Replan the worlds whose next action would touch a box at its next position, or end where a box
        will be one step later (where no move could leave it), in place."""
        dt, size = sim.world.dt_s, sim.world.size_m
        nxt, vel = move_boxes(sim.boxes, sim.box_vel, dt, size)
        after, _ = move_boxes(nxt, vel, dt, size)

        def unsafe(acts: np.ndarray, worlds: np.ndarray) -> np.ndarray:
            ends = sim.move_ends(acts, worlds)
            doomed = points_in_boxes(ends, after[:, :, worlds]).any(axis=0)
            return sim.move_hits(acts, nxt, worlds) | doomed

        every = np.arange(sim.num_worlds)
        for i in np.flatnonzero(unsafe(actions, every)):
            one = np.array([i])
            self.replans += 1
            # Plan around where the boxes are in the next two steps (a frozen, conservative picture).
            both = np.concatenate([nxt[:, :, i : i + 1], after[:, :, i : i + 1]], axis=1)
            plan = plan_episode(sim, int(i), boxes=both)
            self.plans[int(i)] = list(reversed(plan.actions))
            choices = ([plan.actions[0]] if plan.actions else []) + [HOVER, *range(HOVER)]
            ok = ~unsafe(np.array(choices), np.repeat(one, len(choices)))
            if not ok.any():  # nothing is safe two steps ahead: at least survive the next one
                ok = ~sim.move_hits(np.array(choices), nxt, np.repeat(one, len(choices)))
            if ok.any():
                actions[i] = choices[int(np.argmax(ok))]
