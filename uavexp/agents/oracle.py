"""The oracle: a planner that knows the map, giving the ceiling of what is feasible.

It plans over the UAV's own move lattice (the start plus multiples of the
10 m stride along each axis, inside the airspace): a node is usable when it is
outside every box, an edge when the move's segment touches no box (the
simulator's own :func:`~uavexp.sim.geometry.segment_hits_boxes`), so flying
over what is low enough comes for free. Every move costs the same energy
P(V̄)·Δt, so the fewest moves is also the least energy; breadth-first search
(scipy's csgraph) finds them. The charge decision is taken from the planned
paths' energy: fly straight to the target when the battery lasts, else to the
charging station first and on with a full battery. An episode the oracle
cannot complete is infeasible for any policy that moves on this lattice.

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
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from uavexp.sim.core import HOVER, MOVES, BatchSim
from uavexp.sim.geometry import points_in_boxes, segment_hits_boxes


@dataclass
class Plan:
    """A planned episode: actions in order, whether it charges first, and whether it can succeed."""

    actions: list[int] = field(default_factory=list)
    feasible: bool = False
    charge_first: bool = False

    @property
    def moves(self) -> int:
        return len(self.actions)


class Lattice:
    """The move lattice of world ``i`` of ``sim`` from its current position, as a graph."""

    def __init__(self, sim: BatchSim, i: int) -> None:
        w = sim.world
        s = w.stride_m
        origin = sim.pos[i]
        low = np.array([0.0, 0.0, w.h_min_m])
        high = np.array([w.size_m, w.size_m, w.h_max_m])
        lo_idx = -np.floor((origin - low) / s + 1e-9).astype(int)
        hi_idx = np.floor((high - origin) / s + 1e-9).astype(int)
        self.shape = tuple(int(n) for n in hi_idx - lo_idx + 1)
        self.lo_idx = lo_idx
        self.origin = origin
        self.stride = s
        axes = [origin[d] + s * np.arange(lo_idx[d], hi_idx[d] + 1) for d in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.points = grid
        cols = sim.boxes[:, :, i : i + 1]  # (5, N, 1): broadcasts over any number of points
        free = ~points_in_boxes(grid, cols).any(axis=0) if cols.shape[1] else np.ones(len(grid), bool)
        ids = np.arange(len(grid)).reshape(self.shape)
        if cols.shape[1]:
            # Only moves with an end within one stride of a box can touch it: test those exactly.
            grown = cols.copy()
            grown[0:2] -= s
            grown[2:5] += s
            near = points_in_boxes(grid, grown).any(axis=0)
        rows, cols_ = [], []
        for axis in range(3):
            a = np.take(ids, range(0, self.shape[axis] - 1), axis=axis).ravel()
            b = np.take(ids, range(1, self.shape[axis]), axis=axis).ravel()
            ok = free[a] & free[b]
            a, b = a[ok], b[ok]
            if cols.shape[1] and len(a):
                check = np.flatnonzero(near[a])
                hit = np.zeros(len(a), dtype=bool)
                hit[check] = segment_hits_boxes(grid[a[check]], grid[b[check]], cols).any(axis=0)
                a, b = a[~hit], b[~hit]
            rows.append(a)
            cols_.append(b)
        r = np.concatenate(rows)
        c = np.concatenate(cols_)
        self.n = n = len(grid)
        self.graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n)).tocsr()
        self.free = free

    def node_of(self, point: np.ndarray) -> int:
        idx = np.rint((point - self.origin) / self.stride).astype(int) - self.lo_idx
        return int(np.ravel_multi_index(tuple(idx), self.shape))

    def moves_from(self, centre: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Fewest moves from every node into the ball (inf where unreachable), and each node's next node."""
        region = np.flatnonzero(self.free & (np.linalg.norm(self.points - centre, axis=1) <= radius))
        if len(region) == 0:
            return np.full(self.n, np.inf), np.full(self.n, -9999)
        dist, pred, _ = dijkstra(
            self.graph, directed=False, indices=region, unweighted=True, min_only=True, return_predecessors=True
        )
        return dist, pred

    def actions_along(self, start: int, pred: np.ndarray) -> tuple[list[int], int]:
        """Actions from ``start`` following predecessors to the region; returns them and the last node."""
        actions = []
        node = start
        while True:
            nxt = int(pred[node])
            if nxt < 0:  # in the region
                return actions, node
            delta = np.rint((self.points[nxt] - self.points[node]) / self.stride)
            actions.append(int(np.flatnonzero((delta == MOVES).all(axis=1))[0]))
            node = nxt


def plan_episode(sim: BatchSim, i: int) -> Plan:
    """Plan world ``i`` from its current state: direct if the battery lasts, else via the charging station."""
    lattice = Lattice(sim, i)
    radius = sim.world.goal_radius_m
    e_move = sim.energy.move_energy_j
    start = lattice.node_of(sim.pos[i])
    battery = sim.battery_j[i]
    # Search from the goal regions outwards (the graph is undirected), then read the path off the predecessors.
    to_target, pred_t = lattice.moves_from(sim.target[i], radius)
    n = to_target[start]
    if np.isfinite(n) and battery - (n - 1) * e_move > 0:
        actions, _ = lattice.actions_along(start, pred_t)
        return Plan(actions=actions, feasible=True)
    to_cs, pred_c = lattice.moves_from(sim.cs[i], radius)
    m = to_cs[start]
    if np.isfinite(m) and battery - (m - 1) * e_move > 0:
        first, at_cs = lattice.actions_along(start, pred_c)
        n2 = to_target[at_cs]
        if np.isfinite(n2) and sim.energy.capacity_j - (n2 - 1) * e_move > 0:
            second, _ = lattice.actions_along(at_cs, pred_t)
            return Plan(actions=first + second, feasible=True, charge_first=True)
    if np.isfinite(n):
        actions, _ = lattice.actions_along(start, pred_t)
        return Plan(actions=actions, feasible=False)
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
