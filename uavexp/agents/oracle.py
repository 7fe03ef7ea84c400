"""The oracle: a planner that knows the map, giving the ceiling of what is feasible.

It plans with :mod:`uavexp.sim.planner`, the fewest moves over the UAV's own
move lattice (the start plus multiples of the 10 m stride along each axis,
inside the airspace), using the simulator's own box tests, so flying over what
is low enough comes for free. Every move costs the same energy P(V̄)·Δt, so the
fewest moves is also the least energy. The charge decision is taken from the
planned paths' energy: fly straight to the target when the battery lasts, else
to the charging station first and on with a full battery. An episode the
oracle cannot complete is infeasible for any policy that moves on this lattice.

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
from uavexp.sim.planner import UNREACHED, Grid


@dataclass
class Plan:
    """A planned episode: actions in order, whether it charges first, and whether it can succeed."""

    actions: list[int] = field(default_factory=list)
    feasible: bool = False
    charge_first: bool = False

    @property
    def moves(self) -> int:
        return len(self.actions)


def plan_episode(sim: BatchSim, i: int) -> Plan:
    """Plan world ``i`` from its current state: direct if the battery lasts, else via the charging station."""
    grid = Grid(sim.pos[i], sim.boxes[:, :, i : i + 1], sim.world)
    radius = sim.world.goal_radius_m
    e_move = sim.energy.move_energy_j
    start = grid.node_of(sim.pos[i])
    battery = sim.battery_j[i]
    # Distances from the goal regions outwards (the graph is undirected); the path walks down them.
    # The move actions 0-5 are the planner's DIRECTIONS in the same order.
    to_target = grid.distances(grid.goal_nodes(sim.target[i], radius))
    n = to_target[start]
    if n != UNREACHED and battery - (n - 1) * e_move > 0:
        return Plan(actions=grid.descend(start, to_target)[0], feasible=True)
    to_cs = grid.distances(grid.goal_nodes(sim.cs[i], radius))
    m = to_cs[start]
    if m != UNREACHED and battery - (m - 1) * e_move > 0:
        first, at_cs = grid.descend(start, to_cs)
        n2 = to_target[at_cs]
        if n2 != UNREACHED and sim.energy.capacity_j - (n2 - 1) * e_move > 0:
            return Plan(actions=first + grid.descend(at_cs, to_target)[0], feasible=True, charge_first=True)
    if n != UNREACHED:
        return Plan(actions=grid.descend(start, to_target)[0], feasible=False)
    return Plan(feasible=False)


class OraclePolicy:
    """Evaluation policy: plans each episode when it starts (needs the world, not only the observation).

    ``run_episodes`` calls :meth:`start` with the simulator and the slots that began an episode.
    """

    needs_world = True

    def __init__(self) -> None:
        self.plans: dict[int, list[int]] = {}
        self.info: dict[int, Plan] = {}

    def start(self, sim: BatchSim, slots: Any) -> None:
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
                actions[i] = queue.pop()
        return actions, state
