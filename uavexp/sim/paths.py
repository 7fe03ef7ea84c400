"""Shortest lattice paths to each world's goals, looked up per step: the guided observation and the geodesic reward.

:class:`GoalDistances` keeps, per world of a batch, the fewest-move distance
field of its target and of its charging station, searched from the goal on
:mod:`uavexp.sim.planner`'s lattice when first asked for. The guided
observation reads, per move, how the distance changes
(:meth:`GoalDistances.path_next`); the geodesic reward reads the distance itself.

Once the process compiles its searches (:data:`~uavexp.sim.planner.COMPILE_AFTER`),
the search is lazy: an A* from the goal toward the UAV's node
(:func:`~uavexp.sim.lazy._goal_search`) that stops as soon as the nodes
asked about have their distances, and resumes where it stopped when a later
step asks about a node it has not settled; the whole lookup of a step is one
compiled call (:func:`~uavexp.sim.lazy._lookup`). Over urban10 episodes of
random actions it settles 19 % of the lattice's nodes, where a whole field is
100 %; the distances are the same integers, so the observations are the same
bit for bit. Before that (a short process) each field is one search of the
whole lattice (:meth:`~uavexp.sim.planner.Grid.distances`).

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

from uavexp.sim import lazy, planner
from uavexp.sim.config import WorldConfig
from uavexp.sim.lattice import ball_nodes, box_ranges, lattice, thin_boxes
from uavexp.sim.lazy import _COORD_MASK, EXHAUSTED, NOT_STARTED
from uavexp.sim.planner import UNREACHED, Grid

#: f buckets the lazy search settles beyond the last one asked for (``state[3]`` of
#: :func:`~uavexp.sim.lazy._goal_search`): a reserve for the UAV's next steps, so that fewer steps resume
#: the search.
RESERVE = 2


class GoalDistances:
    """Shortest lattice distances (metres) to each world's target and charging station, looked up per step.

    Each world's distance fields (target, station) are searched when first asked for, each into a row of one
    array of the largest lattice size, so that the lookup for all worlds is one gather. Where the nearest node
    has no path (a position clipped off the lattice at the airspace boundary, or a goal walled in), the
    distance falls back to √3 times the straight line, the L1 bound's worst case.

    Everything of an episode is kept per row (``rows[i]``, world i's), so that a batch that shrinks
    (:meth:`keep`) renumbers its worlds, not the arrays.
    """

    def __init__(self, num_worlds: int, world: WorldConfig) -> None:
        self.world = world
        s = world.stride_m
        extent = np.array([world.size_m, world.size_m, world.h_max_m - world.h_min_m])
        self.max_padded = np.floor(extent / s + 1e-9).astype(int) + 3
        self.max_nodes = int(np.prod(self.max_padded))
        b = num_worlds
        planner.expect_searches(2 * b)  # each world's two fields at the first reset
        # Uninitialised (no page is touched before a field is written): a row is read only after its search
        # starts, which writes the whole lattice's nodes.
        self.fields = np.empty((2, b, self.max_nodes), dtype=np.int32)
        #: World i's row of every per-episode array.
        self.rows = np.arange(b)
        # Per row: the lattice ([origin, lowest node index, node counts], as floats, for the compiled lookup),
        # its boxes and goals.
        self.geometry = np.zeros((b, 9))
        self.goals = np.zeros((2, b, 3))
        self.ranges = np.zeros((b, 0, 5), dtype=np.int64)
        self.n_ranges = np.zeros(b, dtype=np.int64)
        self._axes: list[list[np.ndarray]] = [[np.zeros(1)] * 3] * b
        self._cols: list[np.ndarray] = [np.zeros((5, 0, 1))] * b
        #: Rows whose fields are searched whole (Grid.distances): a box thinner than a stride forbids moves
        #: between free nodes, which the lazy search does not read.
        self._whole = np.zeros(b, dtype=bool)
        self._grids: list[Grid | None] = [None] * b
        # Per field, [target or station, row] (lazy._lookup).
        r_nodes = int(np.floor(2 * world.goal_radius_m / s + 1e-9)) + 2  # nodes of the goal ball along an axis
        self.bound = np.full((2, b), NOT_STARTED, dtype=np.int64)
        self.fstate = np.zeros((2, b, 14), dtype=np.int64)
        self.fstate[:, :, 6] = RESERVE
        self.cand = np.zeros((2, b, r_nodes**3), dtype=np.int64)
        self.n_cand = np.zeros((2, b), dtype=np.int64)
        self.seeds = np.zeros((2, b, 2, r_nodes**3), dtype=np.int64)
        self.n_seeds = np.zeros((2, b), dtype=np.int64)
        #: The open nodes of the fields searched so far, appended (``pool_top[0]``: the end).
        self.pool = np.empty(max(1 << 16, 2 * b * 4096), dtype=np.int64)
        self.pool_top = np.zeros(4, dtype=np.int64)

    def reset(self, i: int, pos: np.ndarray, cols: np.ndarray, target: np.ndarray, cs: np.ndarray) -> None:
        """A new episode in world ``i``: its lattice (the boxes as they are now) and goals; no search yet."""
        r = int(self.rows[i])
        origin, lo_idx, shape, axes = lattice(pos, self.world)
        self.geometry[r] = (*origin, *lo_idx, *shape)
        self._axes[r] = axes
        ranges = box_ranges(axes, cols)
        if len(ranges) > self.ranges.shape[1]:
            grown = np.zeros((len(self.ranges), len(ranges), 5), dtype=np.int64)
            grown[:, : self.ranges.shape[1]] = self.ranges
            self.ranges = grown
        self.ranges[r, : len(ranges)] = ranges
        self.n_ranges[r] = len(ranges)
        self._cols[r] = np.array(cols, dtype=float)  # a copy: moving boxes move on, the fields do not
        thin = thin_boxes(axes, cols, self.world.stride_m).shape[1] > 0
        self._whole[r] = thin or max(shape) + 2 > _COORD_MASK
        self._grids[r] = None
        self.goals[0, r], self.goals[1, r] = target, cs
        self.bound[:, r] = NOT_STARTED
        self.fstate[:, r, 13] = 0

    def _grid(self, r: int) -> Grid:
        """Row ``r``'s :class:`Grid`, built on first need."""
        grid = self._grids[r]
        if grid is None:
            grid = self._grids[r] = Grid(self.geometry[r, :3], self._cols[r], self.world)
        return grid

    def _search_whole(self, which: int, r: int) -> None:
        """Row ``r``'s field ``which`` by one search of the whole lattice (numpy frontiers or compiled)."""
        grid = self._grid(r)
        grid.distances(grid.goal_nodes(self.goals[which, r], self.world.goal_radius_m), out=self.fields[which, r])
        self.bound[which, r] = EXHAUSTED

    def _handle(self, code: int, spill: np.ndarray) -> None:
        """What :func:`lazy._lookup` returned ``code`` (not 0) for: the open nodes a search left in ``spill``
        filed (1), or a goal's nodes its compiled test could not tell found by :func:`ball_nodes` (2)."""
        which, row, m = (int(v) for v in self.pool_top[1:])
        if code == 2:
            pad = self.geometry[row, 6:].astype(int) + 2
            nodes = ball_nodes(self._axes[row], (pad[0], pad[1], pad[2]), self.goals[which, row],
                               self.world.goal_radius_m)  # fmt: skip
            self.cand[which, row, : len(nodes)] = nodes
            self.n_cand[which, row] = len(nodes)
            self.fstate[which, row, 13] = 1
            return
        # The pool is full: the live fields' open nodes packed at its start, each with as much room again.
        st = self.fstate
        live = [
            (w, r)
            for w in range(2)
            for r in range(self.bound.shape[1])
            if NOT_STARTED < self.bound[w, r] < EXHAUSTED and (w, r) != (which, row)
        ]
        sizes = [int(st[w, r, 8:12].sum()) for w, r in live]
        need = 2 * (sum(sizes) + m)
        pool = np.empty(max(len(self.pool), 2 * need), dtype=np.int64)
        st[:, :, 12] = 0
        top = 0
        for (w, r), n in zip([*live, (which, row)], [*sizes, m]):
            src = spill[:m] if (w, r) == (which, row) else self.pool[st[w, r, 7] : st[w, r, 7] + n]
            pool[top : top + n] = src
            st[w, r, 7], st[w, r, 12] = top, 2 * n
            top += 2 * n
        self.pool = pool
        self.pool_top[0] = top

    def retarget_stations(self, idx: np.ndarray, cs: np.ndarray) -> None:
        """Worlds ``idx``' charge goals are now ``cs`` (K, 3), others of several stations: their fields are
        searched again when asked for."""
        r = self.rows[idx]
        self.goals[1, r] = cs
        self.bound[1, r] = NOT_STARTED
        self.fstate[1, r, 13] = 0

    def keep(self, idx: np.ndarray) -> None:
        """Keep only worlds ``idx``, renumbered 0, 1, ... in that order (:meth:`BatchSim.keep_worlds`)."""
        self.rows = self.rows[idx]

    def _prepare(self, which: np.ndarray, rows: np.ndarray) -> bool:
        """Search whole the fields of ``which``/``rows`` not searched yet that the lazy search does not take
        (every one before the process compiles its searches, after that those of lattices with thin boxes);
        whether the compiled lookup is to run."""
        compiling = planner.compiling()
        if compiling and not self._whole.any():
            return True
        pending = np.flatnonzero(self.bound[which, rows] == NOT_STARTED)
        for w, r in {(int(which[k]), int(rows[k])) for k in pending}:
            if not compiling or self._whole[r]:
                self._search_whole(w, r)
        return compiling

    def _compiled_args(self) -> tuple[object, ...]:
        """The arguments of :func:`lazy._lookup` after its points, but for its output."""
        buckets, spill = lazy.search_buffers(self.max_nodes)
        w = self.world
        return (
            float(w.stride_m), float(w.goal_radius_m), self.geometry, self.goals, self.fields, self.bound,
            self.fstate, self.seeds, self.n_seeds, self.cand, self.n_cand, self.ranges, self.n_ranges, self.pool,
            self.pool_top, buckets, spill,
        )  # fmt: skip

    def moves(self, pos: np.ndarray, to_target: np.ndarray, worlds: np.ndarray | None = None) -> np.ndarray:
        """Fewest lattice moves (K,) int from the nearest node of ``pos`` (K, 3) of ``worlds`` (default: all)
        to the target where ``to_target``, else to the charging station; :data:`UNREACHED` where no path is."""
        which = np.where(to_target, 0, 1)
        worlds = np.arange(len(pos)) if worlds is None else np.asarray(worlds)
        rows = self.rows[worlds]
        if not self._prepare(which, rows):  # every field asked for is whole
            g = self.geometry[rows]
            pad = g[:, 6:].astype(np.int64) + 2
            i = np.rint((pos - g[:, :3]) / self.world.stride_m).astype(np.int64) - g[:, 3:6].astype(np.int64)
            i = np.clip(i, 0, pad - 3) + 1
            flat = (i[:, 0] * pad[:, 1] + i[:, 1]) * pad[:, 2] + i[:, 2]
            return self.fields[which, rows, flat]
        out = np.empty(len(pos), dtype=np.int32)
        lookup = lazy.lookup()[0]
        pos = np.ascontiguousarray(pos, dtype=float)
        while code := lookup(pos, which, rows, *self._compiled_args(), out):
            self._handle(code, lazy.search_buffers(self.max_nodes)[1])
        return out

    def __call__(self, pos: np.ndarray, to_target: np.ndarray, worlds: np.ndarray | None = None) -> np.ndarray:
        """Distances (K,) from ``pos`` (K, 3) of ``worlds`` (default: all) to the target where ``to_target``,
        else to the charging station."""
        worlds = np.arange(len(pos)) if worlds is None else np.asarray(worlds)
        moves = self.moves(pos, to_target, worlds)
        which = np.where(to_target, 0, 1)
        straight = np.linalg.norm(self.goals[which, self.rows[worlds]] - pos, axis=1)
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
        if self._prepare(np.where(to_target, 0, 1), self.rows[worlds]):
            out = np.empty((b, m), dtype=np.float32)
            path_next = lazy.lookup()[1]
            args = (np.ascontiguousarray(pos, dtype=float), np.ascontiguousarray(ends, dtype=float),
                    np.ascontiguousarray(touch), np.ascontiguousarray(to_target), self.rows[worlds])  # fmt: skip
            while code := path_next(*args, *self._compiled_args(), out):
                self._handle(code, lazy.search_buffers(self.max_nodes)[1])
            return out
        # One lookup for the UAV's node and its moves' ends: (B', 1 + M).
        points = np.concatenate([pos[:, None, :], ends], axis=1).reshape(b * (m + 1), 3)
        found = self.moves(points, np.repeat(to_target, m + 1), np.repeat(worlds, m + 1)).reshape(b, m + 1)
        here, there = found[:, 0], found[:, 1:]
        delta = np.where(there == UNREACHED, 1, np.clip(there - here[:, None], -1, 1))
        return np.where(touch, 1, np.where(here[:, None] == UNREACHED, 0, delta)).astype(np.float32)
