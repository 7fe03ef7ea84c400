"""Shortest paths on the UAV's move lattice: the planner behind ``selector.metric=planner`` and the oracle.

The lattice of a world is its start point plus multiples of the stride along
each axis, inside the airspace. A node is free when it is outside every box
(:func:`~uavexp.sim.geometry.points_in_boxes`, the simulator's test); a move
between two free neighbours is allowed unless its segment crosses a box
thinner than one stride (checked with the simulator's
:func:`~uavexp.sim.geometry.segment_hits_boxes`). Every move costs the same
energy P(V̄)·Δt, so the fewest moves is also the least energy, and a
breadth-first search finds them. The search runs over numpy frontiers on a
grid padded with one blocked layer, so it needs no graph and no bounds checks,
and it can stop as soon as the goals it was asked about are reached.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> from uavexp.sim.geometry import columns, to_boxes
    >>> world = WorldConfig(n_obstacles=1)
    >>> wall = columns(to_boxes([[190, 0, 20, 1000, 150]])[None])  # 20 m thick, 150 m tall, across the map
    >>> grid = Grid(np.array([100.0, 100.0, 50.0]), wall, world)
    >>> target = grid.goal_nodes(np.array([300.0, 100.0, 50.0]), world.goal_radius_m)
    >>> grid.search([target])  # 10 strides up, 19 across, 10 down: over the wall
    [39]
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from uavexp.sim.config import WorldConfig
from uavexp.sim.geometry import segment_hits_boxes
from uavexp.sim.lattice import DIRECTIONS, ball_nodes, box_ranges, lattice, thin_boxes, wall_entries

UNREACHED = -1
#: The move directions, a constant of the compiled search.
N_DIRECTIONS = len(DIRECTIONS)


def _bfs_distances(
    allowed: np.ndarray,
    offsets: np.ndarray,
    free: np.ndarray,
    sources: np.ndarray,
    dist: np.ndarray,
    queue: np.ndarray,
    table: bool,
) -> np.ndarray:
    """Fewest moves (int32) from every node into ``sources`` (:data:`UNREACHED` where none): a queue over the
    flat nodes, compiled (about 1 ms on a paper world's 190k nodes, against 10-20 ms for :meth:`Grid._layers`'s
    numpy frontiers; int32 and the constant direction count halve it against int64 and a loop bound read from
    the array). The move graph is undirected, so the search runs outward from the sources. It writes into
    ``dist`` and uses ``queue`` (int32, one entry per node each), the caller's buffers: fresh ones of that size
    cost page faults every time.

    ``table``: the moves allowed are the (6, nodes) ``allowed`` table's (a world with boxes thinner than a
    stride, whose moves between free nodes may cross one); else every move between free neighbours is, read
    from ``free`` (one byte per node), and ``allowed`` is not read (any (6, 1) array). Without the table the
    grid needs none built (0.3-0.4 ms less) and the search reads less memory (0.96 ms against 1.25 ms on
    urban10 worlds). The one branch costs nothing measurable against a kernel per case (0.991x, the median of
    paired timings on 6 worlds, 3 of them with a thin box, by the script in BENCHMARKS.md; the same distances).
    The nodes it queues are free, so a move's end is inside the padded grid."""
    dist[:] = UNREACHED
    tail = 0
    for s in sources:
        if free[s] and dist[s] == UNREACHED:
            dist[s] = 0
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        u = queue[head]
        head += 1
        du = dist[u] + 1
        for d in range(N_DIRECTIONS):
            v = u + offsets[d]
            if (allowed[d, u] if table else free[v]) and dist[v] == UNREACHED:
                dist[v] = du
                queue[tail] = v
                tail += 1
    return dist


_compiled: dict[Callable[..., Any], Callable[..., Any]] = {}
#: Whole-lattice searches a process runs with numpy frontiers (about 10 ms each) before it compiles the
#: search (numba's import and the compiled function's load cost 0.7-1.4 s once, then about 1 ms each): a
#: short job (an evaluation of a few episodes, a test's process) never pays for the compiler.
COMPILE_AFTER = 64
_searches = 0


def expect_searches(n: int) -> None:
    """This process is about to run ``n`` searches (the first fields of a batch of worlds): from
    :data:`COMPILE_AFTER` of them on, they run compiled from the first, as they would after that many.

    A batch of 64 guided worlds (training, an evaluation of 1000 episodes) thus never runs the slower numpy
    searches first; a short job's few worlds still never import the compiler.

    Example:
        >>> before = compiling()
        >>> expect_searches(2)
        >>> compiling() == before
        True
    """
    global _searches
    if n >= COMPILE_AFTER:
        _searches = max(_searches, COMPILE_AFTER)


def count_search() -> bool:
    """Counts one search (:meth:`Grid.distances`, a field of :class:`~uavexp.sim.paths.GoalDistances`) and
    says whether it runs compiled: once a search is compiled, or after :data:`COMPILE_AFTER` searches."""
    global _searches
    _searches += 1
    return bool(_compiled) or _searches > COMPILE_AFTER


_queues: dict[int, np.ndarray] = {}


def _queue(n: int) -> np.ndarray:
    """A search's queue of ``n`` nodes, reused by the searches of this thread (a fresh one faults its pages in
    each time)."""
    key = threading.get_ident()
    buf = _queues.get(key)
    if buf is None or len(buf) < n:
        buf = _queues[key] = np.empty(n, dtype=np.int32)
    return buf[:n]


def compiling() -> bool:
    """Whether the searches run compiled now (:data:`COMPILE_AFTER`), without counting one."""
    return bool(_compiled) or _searches >= COMPILE_AFTER


def compiled(function: Callable[..., Any]) -> Callable[..., Any]:
    """``function`` (one of this module's searches) compiled with numba (cached on disk beside this module),
    on first use."""
    if function not in _compiled:
        import numba

        _compiled[function] = numba.njit(cache=True, nogil=True)(function)
    return _compiled[function]


def _bfs() -> Callable[..., np.ndarray]:
    """:func:`_bfs_distances` compiled (:func:`compiled`)."""
    return compiled(_bfs_distances)


#: The ``allowed`` argument of a search without the table (never read).
_NO_TABLE = np.zeros((N_DIRECTIONS, 1), dtype=bool)


#: How many goal nodes (the nearest to the origin) :meth:`Grid.straight_path_fits` tries paths into.
STRAIGHT_GOALS = 32


class Grid:
    """The move lattice of one world around ``origin``; ``cols`` are its boxes, (5, N, 1) columns."""

    def __init__(self, origin: np.ndarray, cols: np.ndarray, world: WorldConfig) -> None:
        self.stride = s = world.stride_m
        self.world = world
        #: The world's boxes, (5, N, 1) columns.
        self.cols = cols
        self.origin, self.lo_idx, self.shape, self.axes = lattice(origin, world)
        padded = tuple(n + 2 for n in self.shape)
        self.padded = padded
        free = np.zeros(padded, dtype=bool)
        free[1:-1, 1:-1, 1:-1] = True
        for x0, x1, y0, y1, z1 in box_ranges(self.axes, cols):
            # The same closed-footprint, open-roof test as points_in_boxes, on index ranges.
            free[x0:x1, y0:y1, 1:z1] = False
        self.free = free.ravel()
        strides = np.array([padded[1] * padded[2], padded[2], 1])
        #: Flat-index offset of each direction.
        self.offsets = DIRECTIONS @ strides
        thin = thin_boxes(self.axes, cols, s)
        #: The boxes thinner than a stride, (5, K, 1) columns, or None: they forbid moves between free nodes.
        self.thin = thin if thin.shape[1] else None

    @functools.cached_property
    def allowed(self) -> np.ndarray:
        """Per direction (rows), the nodes from which that move is allowed: (6, nodes), built on first use
        (the search of :meth:`distances` needs it only where there are thin boxes)."""
        n = len(self.free)
        allowed = np.empty((len(self.offsets), n), dtype=bool)
        for d, o in enumerate(self.offsets):
            # free & np.roll(free, -o), without the copy: node i and node (i + o) mod n.
            o = int(o) % n
            np.logical_and(self.free[: n - o], self.free[o:], out=allowed[d, : n - o])
            np.logical_and(self.free[n - o :], self.free[:o], out=allowed[d, n - o :])
        if self.thin is not None:
            self._block_thin(self.thin, allowed)
        return allowed

    def _block_thin(self, cols: np.ndarray, allowed: np.ndarray) -> None:
        """Forbid the moves between free nodes whose segment crosses a box thinner than a stride."""
        nodes = np.flatnonzero(self.free)
        points = self.points(nodes)
        for d in range(len(self.offsets)):
            ok = np.flatnonzero(allowed[d][nodes])
            a = nodes[ok]
            if not len(a):
                continue
            hit = segment_hits_boxes(points[ok], points[ok] + DIRECTIONS[d] * self.stride, np.repeat(cols, len(a), 2))
            allowed[d][a[hit.any(axis=0)]] = False

    # ------------------------------------------------------------------ nodes
    def points(self, nodes: np.ndarray) -> np.ndarray:
        """Coordinates (K, 3) of flat node indices."""
        idx = np.stack(np.unravel_index(nodes, self.padded), axis=-1) - 1
        return np.stack([self.axes[d][idx[:, d]] for d in range(3)], axis=-1)

    def node_of(self, point: np.ndarray) -> int:
        """The flat index of the node nearest to ``point``."""
        idx = np.rint((np.asarray(point) - self.origin) / self.stride).astype(int) - self.lo_idx
        idx = np.clip(idx, 0, np.array(self.shape) - 1) + 1
        return int(np.ravel_multi_index(tuple(idx), self.padded))

    def goal_nodes(self, centre: np.ndarray, radius: float) -> np.ndarray:
        """Free nodes within ``radius`` of ``centre`` (flat indices)."""
        flat = ball_nodes(self.axes, self.padded, centre, radius)
        return flat[self.free[flat]]

    def wall_entries(self, centre: np.ndarray, radius: float) -> list[tuple[int, np.ndarray]]:
        """The goal's entries through the airspace's walls (:func:`~uavexp.sim.lattice.wall_entries`): per move
        direction d, the free nodes (flat indices) from which move d, clipped at a wall as the simulator clips
        it, ends within ``radius`` of ``centre`` with its segment touching no box; directions without such
        nodes are left out.

        A goal closer to a wall than the lattice's last layer may hold no node (:meth:`goal_nodes`) and still
        be reached: a target at y = 999.1 m on a lattice whose last y is 990.2 m has no node within 10 m, and
        the +y move from y = 990.2 m, clipped at y = 1000 m, arrives.
        """
        out: list[tuple[int, np.ndarray]] = []
        for d, flat in wall_entries(self.axes, self.padded, centre, radius, self.world):
            flat = flat[self.free[flat]]
            if not len(flat):
                continue
            starts = self.points(flat)
            ends = np.stack([self.clipped_end(int(v), d) for v in flat])
            hit = segment_hits_boxes(starts, ends, np.repeat(self.cols, len(flat), 2)).any(axis=0)
            if (~hit).any():
                out.append((d, flat[~hit]))
        return out

    def clipped_end(self, node: int, direction: int) -> np.ndarray:
        """Where move ``direction`` from ``node`` ends, clipped to the airspace as the simulator clips it."""
        w = self.world
        end = self.points(np.array([node]))[0] + DIRECTIONS[direction] * self.stride
        return np.minimum(np.maximum(end, [0.0, 0.0, w.h_min_m]), [w.size_m, w.size_m, w.h_max_m])

    # ----------------------------------------------------------------- search
    def _layers(self, sources: np.ndarray, limit: int | None = None):
        """Breadth-first layers from ``sources``: yields (distance, frontier) in order."""
        visited = ~self.free
        frontier = np.unique(sources[self.free[sources]])
        visited[frontier] = True
        owner = np.empty(len(visited), dtype=np.int64)
        layer = 0
        step = self.offsets[:, None]
        while len(frontier) and (limit is None or layer <= limit):
            yield layer, frontier
            layer += 1
            # One gather for the six directions; row-major, so in the same order as direction by direction.
            nxt = (frontier + step)[self.allowed[:, frontier]]
            nxt = nxt[~visited[nxt]]
            visited[nxt] = True
            # Drop duplicates without sorting: keep the entry that wrote its index last.
            order = np.arange(len(nxt))
            owner[nxt] = order
            frontier = nxt[owner[nxt] == order]

    def straight_path_fits(self, goals: np.ndarray, limit: int | None = None) -> bool:
        """Whether one of a few paths of straight legs from the origin into ``goals`` is allowed in <= ``limit`` moves.

        The paths, per goal node: the six axis orders of the monotone path (as many moves as the L1 distance),
        and for each altitude of the lattice, the climb or descent to it, the two horizontal legs (x first or y
        first) and the vertical leg onto the goal node. Each move is checked against :attr:`allowed`, the rule
        of :meth:`search`, so True means ``search([goals], limit=limit)`` would find a path; False says
        nothing (search then). Of a large goal set only the :data:`STRAIGHT_GOALS` nodes nearest the origin are
        tried (a goal radius of 300 m holds thousands of nodes, whose paths took 1.4 s per call).
        """
        goals = np.asarray(goals, dtype=np.int64)
        if not len(goals):
            return False
        start = np.array(np.unravel_index(self.node_of(self.origin), self.padded))
        ends = np.stack(np.unravel_index(goals, self.padded), axis=-1)  # (K, 3)
        if len(ends) > STRAIGHT_GOALS:
            ends = ends[np.argpartition(np.abs(ends - start).sum(axis=1), STRAIGHT_GOALS)[:STRAIGHT_GOALS]]
        k = len(ends)
        # Waypoints (K, C, 5, 3): each candidate is four legs, along one axis each (some of length 0).
        perms = ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))
        levels = np.arange(1, self.shape[2] + 1)
        n_cand = len(perms) + 2 * len(levels)
        way: np.ndarray = np.empty((k, n_cand, 5, 3), dtype=np.int64)
        way[:, :, 0] = start
        for c, perm in enumerate(perms):
            w = way[:, c]
            w[:, 1:] = start
            for i, axis in enumerate(perm):
                w[:, i + 1 :, axis] = ends[:, None, axis]
            w[:, 4] = ends
        for first, second, base in ((0, 1, len(perms)), (1, 0, len(perms) + len(levels))):
            w = way[:, base : base + len(levels)]
            w[:, :, 1] = start
            w[:, :, 1, 2] = levels
            w[:, :, 2] = w[:, :, 1]
            w[:, :, 2, first] = ends[:, None, first]
            w[:, :, 3] = w[:, :, 2]
            w[:, :, 3, second] = ends[:, None, second]
            w[:, :, 4] = ends[:, None]
        way = way.reshape(-1, 5, 3)
        delta = np.diff(way, axis=1)  # (C, 4, 3)
        lengths = np.abs(delta).sum(axis=2)  # (C, 4): moves per leg
        if limit is not None:
            fits = lengths.sum(axis=1) <= limit
            way, delta, lengths = way[fits], delta[fits], lengths[fits]
            if not len(way):
                return False
        if (lengths.sum(axis=1) == 0).any():  # the origin is a goal node
            return True
        axis = np.abs(delta).argmax(axis=2)
        # DIRECTIONS: 0 +z, 1 -z, 2 +x, 3 -x, 4 +y, 5 -y.
        direction = np.array([2, 4, 0])[axis] + (np.take_along_axis(delta, axis[..., None], 2)[..., 0] < 0)
        strides = np.array([self.padded[1] * self.padded[2], self.padded[2], 1])
        leg_start = (way[:, :4] * strides).sum(axis=2)  # (C, 4) flat
        n = lengths.ravel()
        leg = np.repeat(np.arange(n.size), n)
        j = np.arange(leg.size) - np.repeat(np.cumsum(n) - n, n)
        d = direction.ravel()[leg]
        nodes = leg_start.ravel()[leg] + j * self.offsets[d]
        blocked_legs = np.bincount(leg[~self.allowed[d, nodes]], minlength=n.size).reshape(lengths.shape)
        return bool((blocked_legs == 0).all(axis=1).any())

    def search(self, goals: list[np.ndarray], start: int | None = None, limit: int | None = None) -> list[int]:
        """Fewest moves from ``start`` (default: the origin) into each goal set; UNREACHED beyond ``limit``."""
        start = self.node_of(self.origin) if start is None else start
        marks = []
        for g in goals:
            m = np.zeros(len(self.free), dtype=bool)
            m[g] = True
            marks.append(m)
        out = [UNREACHED] * len(goals)
        left = len(goals)
        for layer, frontier in self._layers(np.array([start]), limit):
            for k, m in enumerate(marks):
                if out[k] == UNREACHED and m[frontier].any():
                    out[k] = layer
                    left -= 1
            if not left:
                break
        return out

    def distances(self, sources: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Fewest moves from every node into ``sources`` (UNREACHED where none); the graph is undirected.

        ``out``: an int32 array of at least one entry per node, whose first entries receive the distances
        (returned as that view), e.g. a row that is written again and again; default: a new array."""
        sources = np.asarray(sources, dtype=np.int64)
        n = len(self.free)
        dist = np.empty(n, dtype=np.int32) if out is None else out[:n]
        if not count_search():
            dist[:] = self.frontier_distances(sources)
            return dist
        queue = _queue(n)
        table = self.thin is not None
        allowed = self.allowed if table else _NO_TABLE
        return _bfs()(allowed, self.offsets.astype(np.int64), self.free, sources, dist, queue, table)

    def frontier_distances(self, sources: np.ndarray) -> np.ndarray:
        """:meth:`distances` by numpy frontiers (:meth:`_layers`), the search before it is compiled."""
        dist = np.full(len(self.free), UNREACHED, dtype=np.int32)
        for layer, frontier in self._layers(np.asarray(sources, dtype=np.int64)):
            dist[frontier] = layer
        return dist

    def energy_distances(self, sources: np.ndarray, costs: np.ndarray) -> np.ndarray:
        """Least energy from every node into ``sources`` when a move along direction d costs ``costs[d]`` (J):
        Dijkstra (:func:`scipy.sparse.csgraph.dijkstra`) on the reversed move graph; ``inf`` where none.

        With equal costs this is :meth:`distances` times the cost. With a wind the moves differ in energy,
        and the fewest moves need not be the least energy.
        """
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        n = len(self.free)
        tails, heads, weights = [], [], []
        for d, o in enumerate(self.offsets):
            a = np.flatnonzero(self.allowed[d])
            # Reversed edges: node a + o -> a, so the distance from the sources is the distance to them.
            tails.append(a + o)
            heads.append(a)
            weights.append(np.full(len(a), float(costs[d])))
        graph = csr_matrix((np.concatenate(weights), (np.concatenate(tails), np.concatenate(heads))), shape=(n, n))
        sources = np.unique(np.asarray(sources, dtype=np.int64))
        sources = sources[self.free[sources]]
        if not len(sources):
            return np.full(n, np.inf)
        return np.asarray(dijkstra(graph, directed=True, indices=sources, min_only=True))

    def descend(self, start: int, dist: np.ndarray, costs: np.ndarray | None = None) -> tuple[list[int], int]:
        """Directions (indices into DIRECTIONS) down ``dist`` from ``start`` to a source, and the node reached.

        ``dist`` is :meth:`distances` (moves), or with ``costs`` :meth:`energy_distances` of those costs.
        """
        moves: list[int] = []
        node = start
        if costs is None:
            while dist[node] > 0:
                for d, (a, o) in enumerate(zip(self.allowed, self.offsets)):
                    if a[node] and dist[node + o] == dist[node] - 1:
                        moves.append(d)
                        node = int(node + o)
                        break
            return moves, node
        tol = 1e-9 * max(float(np.max(costs)), 1.0)
        while dist[node] > 0 and np.isfinite(dist[node]):
            best, best_d = np.inf, -1
            for d, (a, o) in enumerate(zip(self.allowed, self.offsets)):
                if a[node]:
                    gap = abs(dist[node] - (costs[d] + dist[node + o]))
                    if gap < best:
                        best, best_d = gap, d
            if best > tol * (len(moves) + 1):
                break
            moves.append(best_d)
            node = int(node + self.offsets[best_d])
        return moves, node
