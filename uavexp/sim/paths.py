"""Shortest lattice paths to each world's goals, looked up per step: the guided observation and the geodesic reward.

:class:`GoalDistances` keeps, per world of a batch, the fewest-move distance
field of its target (drawn when its episode starts) and of its charging station
(when first asked for), each one search of the whole lattice
(:meth:`uavexp.sim.planner.Grid.distances`). The guided observation reads, per
move, how the distance changes (:meth:`GoalDistances.path_next`); the geodesic
reward reads the distance itself.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> paths = GoalDistances(1, WorldConfig(n_obstacles=0))
    >>> start, target, station = np.array([100.0, 100.0, 50.0]), np.array([300.0, 100.0, 50.0]), np.zeros(3)
    >>> paths.reset(0, start, np.zeros((5, 0, 1)), target, station)  # an empty sky
    >>> paths.moves(start[None], np.array([True])).tolist()  # 19 strides east, into the 10 m sphere
    [19]
"""

from __future__ import annotations

import numpy as np

from uavexp.sim.config import WorldConfig
from uavexp.sim.planner import UNREACHED, Grid


class GoalDistances:
    """Shortest lattice distances (metres) to each world's target and charging station, looked up per step.

    Each world's distance fields are computed when its episode starts (the
    target's) or first asked for (the station's), and stored in one array of
    the largest lattice size, so that the lookup for all worlds is one
    vectorised gather. Where the nearest node has no path (a position clipped
    off the lattice at the airspace boundary, or a goal walled in), the
    distance falls back to √3 times the straight line, the L1 bound's worst case.
    """

    def __init__(self, num_worlds: int, world: WorldConfig) -> None:
        self.world = world
        s = world.stride_m
        extent = np.array([world.size_m, world.size_m, world.h_max_m - world.h_min_m])
        self.max_padded = np.floor(extent / s + 1e-9).astype(int) + 3
        b = num_worlds
        # Uninitialised (no page is touched before a field is written): a row is read only after _fill.
        self.fields = np.empty((2, b, int(np.prod(self.max_padded))), dtype=np.int32)
        #: World i's row of ``fields``: a batch that shrinks renumbers its worlds, not the fields.
        self.rows = np.arange(b)
        self.ready = np.zeros((2, b), dtype=bool)
        self.origin = np.zeros((b, 3))
        self.lo_idx = np.zeros((b, 3), dtype=np.int64)
        self.shape = np.ones((b, 3), dtype=np.int64)
        self.strides = np.zeros((b, 3), dtype=np.int64)
        self.goals = np.zeros((2, b, 3))
        self._grids: list[Grid | None] = [None] * b

    def reset(self, i: int, pos: np.ndarray, cols: np.ndarray, target: np.ndarray, cs: np.ndarray) -> None:
        """A new episode in world ``i``: its lattice and the target's distance field."""
        grid = Grid(pos, cols, self.world)
        self._grids[i] = grid
        self.origin[i] = grid.origin
        self.lo_idx[i] = grid.lo_idx
        self.shape[i] = grid.shape
        p = grid.padded
        self.strides[i] = (p[1] * p[2], p[2], 1)
        self.goals[0, i], self.goals[1, i] = target, cs
        self.ready[:, i] = False
        self._fill(0, i)

    def _fill(self, which: int, i: int) -> None:
        grid = self._grids[i]
        assert grid is not None
        row = self.fields[which, self.rows[i]]
        dist = grid.distances(grid.goal_nodes(self.goals[which, i], self.world.goal_radius_m), out=row)
        row[len(dist) :] = UNREACHED
        self.ready[which, i] = True

    def retarget_stations(self, idx: np.ndarray, cs: np.ndarray) -> None:
        """Worlds ``idx``' charge goals are now ``cs`` (K, 3), others of several stations: their fields are
        drawn again when asked for."""
        self.goals[1, idx] = cs
        self.ready[1, idx] = False

    def keep(self, idx: np.ndarray) -> None:
        """Keep only worlds ``idx``, renumbered 0, 1, ... in that order (:meth:`BatchSim.keep_worlds`)."""
        for name in ("origin", "lo_idx", "shape", "strides", "rows"):
            setattr(self, name, getattr(self, name)[idx])
        self.ready = self.ready[:, idx]
        self.goals = self.goals[:, idx]
        self._grids = [self._grids[int(i)] for i in idx]

    def moves(self, pos: np.ndarray, to_target: np.ndarray, worlds: np.ndarray | None = None) -> np.ndarray:
        """Fewest lattice moves (K,) int from the nearest node of ``pos`` (K, 3) of ``worlds`` (default: all)
        to the target where ``to_target``, else to the charging station; :data:`UNREACHED` where no path is."""
        which = np.where(to_target, 0, 1)
        worlds = np.arange(len(pos)) if worlds is None else np.asarray(worlds)
        for k in np.flatnonzero(~self.ready[which, worlds]):
            self._fill(int(which[k]), int(worlds[k]))
        idx = np.rint((pos - self.origin[worlds]) / self.world.stride_m).astype(np.int64) - self.lo_idx[worlds]
        idx = np.clip(idx, 0, self.shape[worlds] - 1) + 1
        flat = (idx * self.strides[worlds]).sum(axis=1)
        return self.fields[which, self.rows[worlds], flat]

    def __call__(self, pos: np.ndarray, to_target: np.ndarray, worlds: np.ndarray | None = None) -> np.ndarray:
        """Distances (K,) from ``pos`` (K, 3) of ``worlds`` (default: all) to the target where ``to_target``,
        else to the charging station."""
        worlds = np.arange(len(pos)) if worlds is None else np.asarray(worlds)
        moves = self.moves(pos, to_target, worlds)
        which = np.where(to_target, 0, 1)
        straight = np.linalg.norm(self.goals[which, worlds] - pos, axis=1)
        return np.where(moves >= 0, moves * self.world.stride_m, np.sqrt(3.0) * straight)

    def path_next(
        self, ends: np.ndarray, pos: np.ndarray, to_target: np.ndarray, worlds: np.ndarray, touch: np.ndarray
    ) -> np.ndarray:
        """Per move, how many moves it takes off the shortest path to the current goal (B', M) in [-1, 1].

        ``ends`` (B', M, 3) are where each of M moves of worlds ``worlds`` would end from ``pos`` (B', 3):
        −1 where the move is one step along a shortest path, 0 sideways, +1 away from the goal or into a node
        no path leaves (a box, a walled-in pocket); 0 for every move where the UAV's own node has no path.
        A move whose segment touches a box (``touch``, (B', M), the simulator's test) is +1 whatever its
        nodes say: a box thinner than a stride lies between two free nodes.
        """
        b, m = ends.shape[:2]
        # One gather for the UAV's node and its moves' ends: (B', 1 + M).
        points = np.concatenate([pos[:, None, :], ends], axis=1).reshape(b * (m + 1), 3)
        found = self.moves(points, np.repeat(to_target, m + 1), np.repeat(worlds, m + 1)).reshape(b, m + 1)
        here, there = found[:, 0], found[:, 1:]
        delta = np.where(there == UNREACHED, 1, np.clip(there - here[:, None], -1, 1))
        return np.where(touch, 1, np.where(here[:, None] == UNREACHED, 0, delta)).astype(np.float32)
