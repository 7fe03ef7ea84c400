"""A lazy, resumable search of the fewest lattice moves to a goal: the compiled kernels of the guided observation.

:class:`~uavexp.sim.paths.GoalDistances` asks, per step, the fewest moves from
the UAV's node and its six moves' ends to the target (or the charging
station). A whole breadth-first field per goal and episode costs about 1 ms
compiled, most of the guided observation's time; here an A* from the goal
toward the node first asked about (:func:`_goal_search`) settles only the
nodes it needs and resumes where it stopped when a later step asks about one it
has not settled. The distances are the same integers as the whole field's
(:meth:`uavexp.sim.planner.Grid.distances`), so the observations are the same
bit for bit; ``tests/sim/test_lazy.py`` compares the two on random worlds.

Everything here is compiled with numba (:func:`lookup`) and called through
:class:`~uavexp.sim.paths.GoalDistances`, which holds the per-field state.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from uavexp.sim.planner import UNREACHED, compiled

#: A free node that a lazy search (:func:`_goal_search`) has not reached yet: above every distance, so that
#: one comparison, ``dist[v] > g``, tells a node to (re)label from a blocked one (:data:`UNREACHED`).
UNSEEN = int(np.iinfo(np.int32).max)
#: :func:`_lookup`'s bound of a field not searched yet (no distance is final) and of one searched to the end
#: (every distance is final; :data:`UNSEEN` means no path).
NOT_STARTED, EXHAUSTED = -(2**62), 2**62
#: The bits of each padded coordinate in a lazy search's queue entry (:func:`_goal_search`), above the
#: node's 32-bit flat index: a lattice of at most 1023 nodes along an axis.
_COORD_BITS = 10
_COORD_MASK = (1 << _COORD_BITS) - 1
_X_SHIFT, _Y_SHIFT, _Z_SHIFT = 32, 32 + _COORD_BITS, 32 + 2 * _COORD_BITS


def _template(dist: np.ndarray, padded: np.ndarray, ranges: np.ndarray, n_ranges: int) -> None:
    """Writes a lattice's blocked nodes (:data:`UNREACHED`: the padding and the nodes of the boxes, whose padded
    index ranges are the first ``n_ranges`` rows ``[x0, x1, y0, y1, z1]`` of ``ranges``, z from the floor) and
    its free nodes (:data:`UNSEEN`) into the first ``prod(padded)`` entries of ``dist``: the start of a lazy
    search, the same free nodes as :attr:`Grid.free` without building that array (35 us on a paper world's 200k
    nodes, against 0.35 ms for :class:`Grid`)."""
    px, py, pz = padded[0], padded[1], padded[2]
    dist[: px * py * pz] = UNREACHED
    for x in range(1, px - 1):
        for y in range(1, py - 1):
            base = (x * py + y) * pz
            dist[base + 1 : base + pz - 1] = UNSEEN
    for k in range(n_ranges):
        for x in range(ranges[k, 0], ranges[k, 1]):
            for y in range(ranges[k, 2], ranges[k, 3]):
                base = (x * py + y) * pz
                dist[base + 1 : base + ranges[k, 4]] = UNREACHED


def _goal_search(
    dist: np.ndarray,
    strides: np.ndarray,
    anchor: np.ndarray,
    seeds: np.ndarray,
    n_seeds: int,
    state: np.ndarray,
    saved: np.ndarray,
    saved_n: np.ndarray,
    wants: np.ndarray,
    n_wants: int,
    buckets: np.ndarray,
    spill: np.ndarray,
) -> int:
    """Fewest moves into ``seeds`` (goal nodes), searched lazily: an A* from the goals toward ``anchor`` (the
    padded x, y, z of the node first asked about), resumable, until every node of ``wants`` has its distance.

    The heuristic h is the L1 distance to the anchor, consistent on the unit-cost lattice, so a node's
    distance g is final once every f = g + h below its own is done; a move changes f by 0 (toward the
    anchor) or 2 (away), so four buckets of f, a ring, hold every open node (two parities where goal nodes
    differ in it). Where the guided observation asks about the UAV's node and its six moves' ends, the search
    settles the L1 box between the goal and the UAV and little around it: 19 % of the lattice's nodes over
    the random-action episodes of urban10 worlds (29k of 150k), where a breadth-first search stopped at the
    farthest node asked about settles 48 %. The distances are the same integers, whatever the order.

    ``dist`` is the field (from :func:`_template`: :data:`UNSEEN` where free, :data:`UNREACHED` where
    blocked), every move between free neighbours allowed (no box thinner than a stride); ``strides`` the
    flat strides of x and y (z is 1). ``seeds`` (2, S): the free goal nodes and their f (= h), sorted by f,
    the first ``n_seeds``. ``state`` is [C, seeds in, exhausted, reserve]: the f bucket at hand, how many
    seeds are in the ring, 1 once no open node is left (then every node not reached has no path), and how
    many buckets to settle beyond the last one asked for (a reserve for the next steps' queries, each
    resumption's overhead saved). The open nodes of buckets C..C+3 come in as ``saved`` (``saved_n`` of each)
    and go out into ``spill`` (returned: how many; ``saved_n`` updated), entries of the flat index and the
    padded x, y, z packed (:data:`_COORD_BITS`), so that a move's h needs no division; ``buckets`` (4, nodes)
    int64 is scratch. A node of ``wants`` (2, M: flat index, h; the first ``n_wants``) is done once blocked,
    or its distance g has g + h <= C.
    """
    sx, sy = strides[0], strides[1]
    x0, y0, z0 = anchor[0], anchor[1], anchor[2]
    c = state[0]
    sp = state[1]
    heads = np.zeros(4, dtype=np.int64)
    tails = np.zeros(4, dtype=np.int64)
    off = 0
    for k in range(4):
        b = (c + k) & 3
        m = saved_n[k]
        buckets[b, :m] = saved[off : off + m]
        tails[b] = m
        off += m
    stop = -1
    while True:
        while sp < n_seeds and seeds[1, sp] <= c + 3:  # goal nodes join when their f is in the ring
            s = seeds[0, sp]
            b = seeds[1, sp] & 3
            sp += 1
            if dist[s] > 0:
                dist[s] = 0
                x = s // sx
                y = (s - x * sx) // sy
                z = s - x * sx - y * sy
                buckets[b, tails[b]] = s | (x << _X_SHIFT) | (y << _Y_SHIFT) | (z << _Z_SHIFT)
                tails[b] += 1
        if stop < 0:
            ready = True
            for k in range(n_wants):
                d = dist[wants[0, k]]
                if d != UNREACHED and (d == UNSEEN or d + wants[1, k] > c):
                    ready = False
                    break
            if ready:
                stop = c + state[3]
        if stop >= 0 and c >= stop:
            break
        b = c & 3
        b2 = (c + 2) & 3
        cur = buckets[b]  # the bucket at hand, f = c, and the one a move away from the anchor fills, f = c + 2
        nxt = buckets[b2]
        head = heads[b]
        tail = tails[b]
        tail2 = tails[b2]
        while head < tail:
            e = cur[head]
            head += 1
            u = e & 0xFFFFFFFF
            x = (e >> _X_SHIFT) & _COORD_MASK
            y = (e >> _Y_SHIFT) & _COORD_MASK
            z = (e >> _Z_SHIFT) & _COORD_MASK
            g = dist[u]
            if g + abs(x - x0) + abs(y - y0) + abs(z - z0) != c:
                continue  # an entry left behind when the node's distance went down to a lower f
            g += 1
            # The six moves, in the order of DIRECTIONS: each node v it improves goes into f = c (toward the
            # anchor along that axis) or c + 2, its entry the move's offset and coordinate step from e.
            if dist[u + 1] > g:
                dist[u + 1] = g
                if z < z0:
                    cur[tail] = e + 1 + (1 << _Z_SHIFT)
                    tail += 1
                else:
                    nxt[tail2] = e + 1 + (1 << _Z_SHIFT)
                    tail2 += 1
            if dist[u - 1] > g:
                dist[u - 1] = g
                if z > z0:
                    cur[tail] = e - 1 - (1 << _Z_SHIFT)
                    tail += 1
                else:
                    nxt[tail2] = e - 1 - (1 << _Z_SHIFT)
                    tail2 += 1
            if dist[u + sx] > g:
                dist[u + sx] = g
                if x < x0:
                    cur[tail] = e + sx + (1 << _X_SHIFT)
                    tail += 1
                else:
                    nxt[tail2] = e + sx + (1 << _X_SHIFT)
                    tail2 += 1
            if dist[u - sx] > g:
                dist[u - sx] = g
                if x > x0:
                    cur[tail] = e - sx - (1 << _X_SHIFT)
                    tail += 1
                else:
                    nxt[tail2] = e - sx - (1 << _X_SHIFT)
                    tail2 += 1
            if dist[u + sy] > g:
                dist[u + sy] = g
                if y < y0:
                    cur[tail] = e + sy + (1 << _Y_SHIFT)
                    tail += 1
                else:
                    nxt[tail2] = e + sy + (1 << _Y_SHIFT)
                    tail2 += 1
            if dist[u - sy] > g:
                dist[u - sy] = g
                if y > y0:
                    cur[tail] = e - sy - (1 << _Y_SHIFT)
                    tail += 1
                else:
                    nxt[tail2] = e - sy - (1 << _Y_SHIFT)
                    tail2 += 1
        heads[b] = 0
        tails[b] = 0
        tails[b2] = tail2
        if sp == n_seeds and tails[0] + tails[1] + tails[2] + tails[3] == heads[0] + heads[1] + heads[2] + heads[3]:
            state[2] = 1  # nothing open: every distance is final, every node not reached has no path
            break
        c += 1
    state[0] = c
    state[1] = sp
    off = 0
    for k in range(4):
        b = (c + k) & 3
        m = tails[b] - heads[b]
        spill[off : off + m] = buckets[b, heads[b] : tails[b]]
        saved_n[k] = m
        off += m
    return off


def _ball_nodes(out: np.ndarray, geometry: np.ndarray, centre: np.ndarray, stride: float, radius: float) -> int:
    """:func:`ball_nodes` of a lattice (``geometry``: a row of :func:`_lookup`'s) into ``out``: how many, or -1
    where a node lies so close to the sphere that the order of the three squares' sum could decide (numpy's
    norm has one order, this checks all three; the caller then asks :func:`ball_nodes`). The node coordinates
    are :func:`lattice`'s axes, the same float operations."""
    lo = np.empty((3, 2), dtype=np.int64)
    for d in range(3):  # each axis's nodes within the radius: a run, the axes being sorted
        first, last = -1, -2
        for j in range(int(geometry[6 + d])):
            if abs(geometry[d] + stride * float(int(geometry[3 + d]) + j) - centre[d]) <= radius:
                if first < 0:
                    first = j
                last = j
        lo[d, 0], lo[d, 1] = first, last
    py, pz = int(geometry[7]) + 2, int(geometry[8]) + 2
    m = 0
    for i in range(lo[0, 0], lo[0, 1] + 1):
        dx = geometry[0] + stride * float(int(geometry[3]) + i) - centre[0]
        for j in range(lo[1, 0], lo[1, 1] + 1):
            dy = geometry[1] + stride * float(int(geometry[4]) + j) - centre[1]
            for k in range(lo[2, 0], lo[2, 1] + 1):
                dz = geometry[2] + stride * float(int(geometry[5]) + k) - centre[2]
                xx, yy, zz = dx * dx, dy * dy, dz * dz
                inside = np.sqrt((xx + yy) + zz) <= radius
                if inside != (np.sqrt(xx + (yy + zz)) <= radius) or inside != (np.sqrt((xx + zz) + yy) <= radius):
                    return -1
                if inside:
                    out[m] = ((i + 1) * py + j + 1) * pz + k + 1
                    m += 1
    return m


#: :func:`_template`, :func:`_goal_search`, :func:`_ball_nodes` and :func:`_lookup` compiled, for the compiled
#: functions that call them (set by :func:`lookup`).
_template_jit: Any = None
_goal_search_jit: Any = None
_ball_nodes_jit: Any = None
_lookup_jit: Any = None


def _lookup(
    pos: np.ndarray,
    which: np.ndarray,
    rows: np.ndarray,
    stride: float,
    radius: float,
    geometry: np.ndarray,
    goals: np.ndarray,
    fields: np.ndarray,
    bound: np.ndarray,
    fstate: np.ndarray,
    seeds: np.ndarray,
    n_seeds: np.ndarray,
    cand: np.ndarray,
    n_cand: np.ndarray,
    ranges: np.ndarray,
    n_ranges: np.ndarray,
    pool: np.ndarray,
    pool_top: np.ndarray,
    buckets: np.ndarray,
    spill: np.ndarray,
    out: np.ndarray,
) -> int:
    """:meth:`~uavexp.sim.paths.GoalDistances.moves` in one compiled call: the fewest moves (``out``) from the
    nearest node of each ``pos`` (K, 3) to field ``which`` (0 target, 1 station) of row ``rows``, each field
    started (:func:`_template`, its goal's nodes) and searched on (:func:`_goal_search`) once for all its
    points not final yet.

    Per row r (an episode of a world): ``geometry[r]`` = [origin x, y, z, lowest node index x, y, z, node
    counts x, y, z] (floats) and its boxes' ``ranges`` (:func:`box_ranges`, the first ``n_ranges[r]``). Per
    field (f, r): ``goals[f, r]``; ``bound`` (a distance g at a node is final where g + h <= bound, h its L1
    distance to the anchor: :data:`NOT_STARTED`, :data:`EXHAUSTED` or the f bucket at hand); ``fstate[f, r]``
    = [anchor x, y, z; C, seeds in, exhausted, reserve (:func:`_goal_search`'s state); the offset of its open
    nodes in ``pool``, their counts per bucket (4), the room it has there; 1 where ``cand``/``n_cand`` hold
    its goal's nodes (:func:`ball_nodes`)]; ``seeds``/``n_seeds`` (its goal nodes, sorted by f).

    Returns 0 once ``out`` is written. Where the pool has no room for a field's open nodes they stay in
    ``spill`` and it returns 1 (``pool_top[1:4]``: the field and how many; ``pool_top[0]`` is the pool's end);
    where :func:`_ball_nodes` cannot tell a goal's nodes, 2 (``pool_top[1:3]``: the field). The caller then
    makes room (or fills ``cand``) and calls again: the fields searched stay searched.
    """
    k_all = len(which)
    flat = np.empty(k_all, dtype=np.int64)
    hs = np.empty(k_all, dtype=np.int64)
    late = np.zeros(k_all, dtype=np.bool_)
    for k in range(k_all):
        f, r = which[k], rows[k]
        py, pz = int(geometry[r, 7]) + 2, int(geometry[r, 8]) + 2
        node = 0
        h = 0
        for d in range(3):  # the nearest node, clipped onto the lattice: np.rint, as GoalDistances' numpy lookup
            i = int(np.rint((pos[k, d] - geometry[r, d]) / stride)) - int(geometry[r, 3 + d])
            i = min(max(i, 0), int(geometry[r, 6 + d]) - 1) + 1
            node = node * (py if d == 1 else (pz if d == 2 else 1)) + i
            h += abs(i - fstate[f, r, d])
        flat[k] = node
        hs[k] = h
        late[k] = fields[f, r, node] > bound[f, r] - h
    wants = np.empty((2, k_all), dtype=np.int64)
    for k in range(k_all):
        if not late[k]:
            continue
        f, r = which[k], rows[k]
        px, py, pz = int(geometry[r, 6]) + 2, int(geometry[r, 7]) + 2, int(geometry[r, 8]) + 2
        sx = py * pz
        dist = fields[f, r]
        st = fstate[f, r]
        if bound[f, r] == NOT_STARTED:  # anchored at this field's first point asked about
            if st[13] == 0:
                n = _ball_nodes_jit(cand[f, r], geometry[r], goals[f, r], stride, radius)
                if n < 0:
                    pool_top[1], pool_top[2] = f, r
                    return 2
                n_cand[f, r] = n
            _template_jit(dist, np.array([px, py, pz], dtype=np.int64), ranges[r], n_ranges[r])
            node = flat[k]
            st[0] = node // sx
            st[1] = (node - st[0] * sx) // pz
            st[2] = node - st[0] * sx - st[1] * pz
            m = 0
            for j in range(n_cand[f, r]):
                s = cand[f, r, j]
                if dist[s] == UNREACHED:
                    continue  # the free ones: Grid.goal_nodes
                x = s // sx
                y = (s - x * sx) // pz
                fs = abs(x - st[0]) + abs(y - st[1]) + abs(s - x * sx - y * pz - st[2])
                at = m  # insertion by f
                while at > 0 and seeds[f, r, 1, at - 1] > fs:
                    seeds[f, r, 0, at] = seeds[f, r, 0, at - 1]
                    seeds[f, r, 1, at] = seeds[f, r, 1, at - 1]
                    at -= 1
                seeds[f, r, 0, at] = s
                seeds[f, r, 1, at] = fs
                m += 1
            n_seeds[f, r] = m
            st[3] = seeds[f, r, 1, 0] if m else 0
            st[4] = 0
            st[5] = 0
            st[8:12] = 0  # its room in the pool (st[7], st[12]) is kept for the new open nodes
            bound[f, r] = st[3]
            for j in range(k, k_all):  # h of this field's points, now that it has an anchor
                if late[j] and which[j] == f and rows[j] == r:
                    node = flat[j]
                    x = node // sx
                    y = (node - x * sx) // pz
                    hs[j] = abs(x - st[0]) + abs(y - st[1]) + abs(node - x * sx - y * pz - st[2])
        n_w = 0
        for j in range(k, k_all):  # this field's points not final: searched for in one go
            if late[j] and which[j] == f and rows[j] == r:
                late[j] = False
                wants[0, n_w] = flat[j]
                wants[1, n_w] = hs[j]
                n_w += 1
        if bound[f, r] == EXHAUSTED:
            continue
        m = _goal_search_jit(
            dist, np.array([sx, pz], dtype=np.int64), st[0:3], seeds[f, r], n_seeds[f, r], st[3:7],
            pool[st[7] :], st[8:12], wants, n_w, buckets, spill,
        )  # fmt: skip
        bound[f, r] = EXHAUSTED if st[5] else st[3]
        if m <= st[12]:  # in place
            pool[st[7] : st[7] + m] = spill[:m]
            continue
        top = pool_top[0]
        if top + 2 * m > len(pool):
            pool_top[1], pool_top[2], pool_top[3] = f, r, m
            return 1
        pool[top : top + m] = spill[:m]
        st[7] = top
        st[12] = 2 * m  # room to grow
        pool_top[0] = top + 2 * m
    for k in range(k_all):
        d = fields[which[k], rows[k], flat[k]]
        out[k] = UNREACHED if d == UNSEEN else d
    return 0


def _path_next(
    pos: np.ndarray,
    ends: np.ndarray,
    touch: np.ndarray,
    to_target: np.ndarray,
    rows: np.ndarray,
    stride: float,
    radius: float,
    geometry: np.ndarray,
    goals: np.ndarray,
    fields: np.ndarray,
    bound: np.ndarray,
    fstate: np.ndarray,
    seeds: np.ndarray,
    n_seeds: np.ndarray,
    cand: np.ndarray,
    n_cand: np.ndarray,
    ranges: np.ndarray,
    n_ranges: np.ndarray,
    pool: np.ndarray,
    pool_top: np.ndarray,
    buckets: np.ndarray,
    spill: np.ndarray,
    out: np.ndarray,
) -> int:
    """:meth:`~uavexp.sim.paths.GoalDistances.path_next` in one compiled call into ``out`` (B', M) float32: the
    UAV's node (``pos``, B' x 3) and its M moves' ends (``ends``, B' x M x 3) looked up (:func:`_lookup`, whose
    arguments and return codes the rest are), the same -1 / 0 / +1 as the numpy version (14 us for 64 worlds,
    against about 0.1 ms for its dozen numpy calls around the lookup)."""
    b, m = ends.shape[0], ends.shape[1]
    k_all = b * (m + 1)
    points = np.empty((k_all, 3))
    which = np.empty(k_all, dtype=np.int64)
    point_rows = np.empty(k_all, dtype=np.int64)
    for i in range(b):
        for j in range(m + 1):
            k = i * (m + 1) + j
            for d in range(3):
                points[k, d] = pos[i, d] if j == 0 else ends[i, j - 1, d]
            which[k] = 0 if to_target[i] else 1
            point_rows[k] = rows[i]
    found = np.empty(k_all, dtype=np.int32)
    code = _lookup_jit(
        points, which, point_rows, stride, radius, geometry, goals, fields, bound, fstate, seeds, n_seeds, cand,
        n_cand, ranges, n_ranges, pool, pool_top, buckets, spill, found,
    )  # fmt: skip
    if code:
        return code
    for i in range(b):
        here = found[i * (m + 1)]
        for j in range(m):
            there = found[i * (m + 1) + 1 + j]
            if touch[i, j]:
                v = 1
            elif here == UNREACHED:
                v = 0
            elif there == UNREACHED:
                v = 1
            else:
                v = min(max(there - here, -1), 1)
            out[i, j] = v
    return 0


_buffers: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def search_buffers(n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_goal_search`'s scratch for lattices of up to ``n`` nodes, reused by the searches of this thread:
    its four f buckets (4, n) and the array its open nodes leave in (4n), both int64 (a fresh pair would
    fault its pages in each time)."""
    key = threading.get_ident()
    buf = _buffers.get(key)
    if buf is None or buf[0].shape[1] < n:
        buf = _buffers[key] = (np.empty((4, n), dtype=np.int64), np.empty(4 * n, dtype=np.int64))
    return buf


def lookup() -> tuple[Callable[..., int], Callable[..., int]]:
    """:func:`_lookup` and :func:`_path_next` compiled, with the functions they call (:func:`compiled`)."""
    global _template_jit, _goal_search_jit, _ball_nodes_jit, _lookup_jit
    if _lookup_jit is None:
        _template_jit = compiled(_template)
        _goal_search_jit = compiled(_goal_search)
        _ball_nodes_jit = compiled(_ball_nodes)
        _lookup_jit = compiled(_lookup)
    return _lookup_jit, compiled(_path_next)
