"""Space-time search on the UAV's move lattice among boxes whose motion is known: the oracle on moving boxes.

A state is a lattice node (:mod:`uavexp.sim.lattice`) at a time step. The boxes'
positions at every future step are predicted exactly, by applying
:func:`~uavexp.sim.geometry.move_boxes` step after step as the simulator does,
and an action from node u at step t to step t + 1 (one of the six moves, or
hover as a wait) is allowed when its segment does not touch any box at its
step-(t + 1) position: the step order of :meth:`~uavexp.sim.core.BatchSim.step`
(boxes move first, then the UAV) and the segment test of
:func:`~uavexp.sim.geometry.segment_hits_boxes` (closed footprint, open roof, a
zero-length segment for hover). The test runs on index ranges per box and step,
with every box widened by :data:`MARGIN` (1 µm) on each side and at its roof, and
the goal balls of the target and the stations narrowed by as much, so that the
rounding of positions summed move by move cannot make a planned move touch or a
planned arrival miss: the search never allows a move that the simulator would
call a collision and forbids only moves that pass within 1 µm of a box (or end
within 1 µm of a goal ball's surface).

The search runs layer by layer in time (one layer per step, up to the episode's
step limit) and keeps, per node, the most battery left of any safe path that is
there at that step (:func:`_layered_search`, compiled with numba). Battery only
matters through the states it allows: a state with more battery left does
everything one with less does, so keeping the most per (node, step) is exact.
A move drains its energy from the table of the world's actions; a path dies
when an action leaves the battery empty outside the target and the charging
stations (the simulator's low-battery rule) and, where charging is allowed,
every step ending at a station refills the battery (at once, or by the charge
power per step). The search is therefore exact over space-time on the lattice
and within the step limit, up to the 1 µm margin; :func:`replay` checks a plan
with the simulator's own tests and arithmetic before the oracle flies it.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> world = WorldConfig(n_obstacles=1)
    >>> wall = np.array([190.0, 0.0, 210.0, 1000.0, 200.0]).reshape(5, 1, 1)  # taller than the airspace
    >>> vel = np.zeros((2, 1, 1))
    >>> costs = np.full(7, 100.0)
    >>> found = search(np.array([100.0, 100.0, 50.0]), wall, vel, world, costs, 1e6, 1e6, None,
    ...                np.array([300.0, 100.0, 50.0]), np.zeros((0, 3)), 400)
    >>> found is None  # a wall across the whole map: no way round
    True
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from uavexp.sim.config import WorldConfig
from uavexp.sim.geometry import PAD_HEIGHT, move_boxes, segment_hits_boxes
from uavexp.sim.lattice import ball_nodes, lattice, wall_entries
from uavexp.sim.planner import DIRECTIONS, compiled

#: How much the search widens every box on each side and at its roof (m): positions summed move by move
#: differ from the lattice's coordinates by rounding (about 1e-13 m), and the simulator's slab test widens
#: footprints by 1e-9 m; 1 µm covers both, and forbids only moves that pass within 1 µm of a box.
MARGIN = 1e-6
#: The actions of the search, in the order of ``uavexp.sim.core.MOVES``: the six moves, then hover (a wait).
N_KINDS = len(DIRECTIONS) + 1
#: Outcomes of :func:`replay` (the codes of ``uavexp.sim.core.OUTCOMES``).
SUCCESS, COLLISION, LOW_BATTERY, STUCK = 1, 2, 3, 4


def box_trajectory(boxes: np.ndarray, vel: np.ndarray, dt: float, size: float, steps: int) -> np.ndarray:
    """The boxes (5, N, 1) now and after each of ``steps`` steps: (steps + 1, 5, N), by
    :func:`~uavexp.sim.geometry.move_boxes` step after step, the simulator's own arithmetic."""
    out = np.empty((steps + 1, 5, boxes.shape[1]))
    out[0] = boxes[:, :, 0]
    b, v = boxes, vel
    for t in range(1, steps + 1):
        b, v = move_boxes(b, v, dt, size)
        out[t] = b[:, :, 0]
    return out


def blocked_ranges(axes: list[np.ndarray], trajectory: np.ndarray, stride: float) -> np.ndarray:
    """Per step, box and action, the padded index ranges of the nodes from which that action touches the box at
    that step: (T, N, 7, 6) int64 ``[x0, x1, y0, y1, z0, z1)``.

    From ``segment_hits_boxes``: a move along x from x_i touches a box [x_min, x_max] x [y_min, y_max] of
    height h when y is in [y_min, y_max], z < h and [x_i, x_i + s] meets [x_min, x_max], i.e. x_i in
    [x_min - s, x_max] (x_i in [x_min, x_max + s] backwards); a vertical move touches it when its x, y is in
    the footprint and its lower end below the roof; hover (a zero-length segment) when the node is in the
    box. Every bound is widened by :data:`MARGIN`.
    """
    ax, ay, az = axes
    x0, y0, x1, y1, h = (trajectory[:, k] for k in range(5))  # (T, N) each
    m = MARGIN
    fx0, fx1 = np.searchsorted(ax, x0 - m, "left"), np.searchsorted(ax, x1 + m, "right")
    fy0, fy1 = np.searchsorted(ay, y0 - m, "left"), np.searchsorted(ay, y1 + m, "right")
    px0, mx1 = np.searchsorted(ax, x0 - m - stride, "left"), np.searchsorted(ax, x1 + m + stride, "right")
    py0, my1 = np.searchsorted(ay, y0 - m - stride, "left"), np.searchsorted(ay, y1 + m + stride, "right")
    zk = np.searchsorted(az, h + m, "left")  # nodes below the (widened) roof
    zk = np.where(h > PAD_HEIGHT, zk, 0)  # padding entries block nothing
    zero = np.zeros_like(zk)
    kinds = (
        (fx0, fx1, fy0, fy1, zk),  # up: the lower end is the node
        (fx0, fx1, fy0, fy1, np.where(zk > 0, zk + 1, 0)),  # down: the lower end is the node below
        (px0, fx1, fy0, fy1, zk),  # +x
        (fx0, mx1, fy0, fy1, zk),  # -x
        (fx0, fx1, py0, fy1, zk),  # +y
        (fx0, fx1, fy0, my1, zk),  # -y
        (fx0, fx1, fy0, fy1, zk),  # hover
    )
    out = np.empty((*zk.shape, N_KINDS, 6), dtype=np.int64)
    for k, (a0, a1, b0, b1, z1) in enumerate(kinds):
        out[:, :, k] = np.stack([a0, a1, b0, b1, zero, z1], axis=-1)
    out += 1  # the padding
    return out


def _layered_search(
    ranges: np.ndarray,
    offsets: np.ndarray,
    costs: np.ndarray,
    interior: np.ndarray,
    goal: np.ndarray,
    entry: np.ndarray,
    station: np.ndarray,
    padded: np.ndarray,
    start: int,
    battery: float,
    capacity: float,
    charge_j: float,
    use_stations: bool,
    exhaustive: bool,
    horizon: int,
    left: np.ndarray,
    nxt: np.ndarray,
    stamp: np.ndarray,
    back: np.ndarray,
    found: np.ndarray,
) -> int:
    """Layer by layer in time from ``start`` at step 0 with ``battery``: per node and step the most battery left
    of a safe path there (``left`` and ``nxt``, -1 where none), and the action that led there (``back``,
    (horizon + 1, nodes) int8).

    ``ranges`` (T, N, 7, 6) are :func:`blocked_ranges` (row t: the boxes at step t), stamped into ``stamp``
    (7, nodes) int32 with the step they block. A move into a ``goal`` node ends the path (success whatever the
    battery), as does action k from node u where ``entry[k, u]`` (a move clipped at the airspace's wall into
    the target's ball: the move off the lattice); one into a ``station`` node (where ``use_stations``) refills
    it, at once (``charge_j`` < 0) or by ``charge_j``; any other move must leave battery. With ``exhaustive``
    the search goes on after the first arrival while a later one could leave more battery, else it stops at
    the first arrival's step. Writes the best arrival (step, node, action, battery left) into ``found`` and
    returns its step (0: none)."""
    n = len(interior)
    py, pz = padded[1], padded[2]
    n_boxes = ranges.shape[1]
    cmin = costs.min()
    left[:n] = -1.0
    left[start] = battery
    stamp[:, :] = -1
    best_t, best_v, best_k, best_val = 0, -1, -1, -np.inf
    cur, new = left, nxt
    for t in range(horizon):
        step = t + 1
        for b in range(n_boxes):
            for k in range(7):
                r = ranges[step, b, k]
                for x in range(r[0], r[1]):
                    for y in range(r[2], r[3]):
                        base = (x * py + y) * pz
                        for z in range(r[4], min(r[5], pz)):
                            stamp[k, base + z] = step
        new[:n] = -1.0
        layer_max = -1.0
        for u in range(n):
            have = cur[u]
            if have < 0.0:
                continue
            for k in range(7):
                if stamp[k, u] == step:
                    continue
                v = u + offsets[k]
                after = have - costs[k]
                if not interior[v]:
                    if entry[k, u] and after > best_val and (best_t == 0 or exhaustive or step == best_t):
                        best_t, best_v, best_k, best_val = step, v, k, after
                    continue
                if goal[v]:
                    if after > best_val and (best_t == 0 or exhaustive or step == best_t):
                        best_t, best_v, best_k, best_val = step, v, k, after
                    continue
                if use_stations and station[v]:
                    after = capacity if charge_j < 0.0 else min(max(after, 0.0) + charge_j, capacity)
                elif after <= 0.0:
                    continue
                if after > new[v]:
                    new[v] = after
                    back[step, v] = k
                    if after > layer_max:
                        layer_max = after
        cur, new = new, cur
        if best_t > 0 and (not exhaustive or layer_max - cmin <= best_val):
            break
        if layer_max < 0.0:
            break
    found[0], found[1], found[2] = best_t, best_v, best_k
    found[3] = best_val
    return best_t


_buffers: dict[int, dict[str, np.ndarray]] = {}


def _buffer(name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """A work array of at least ``shape``'s size, reused by this thread's searches (fresh ones fault their pages
    in each time), as that shape."""
    pool = _buffers.setdefault(threading.get_ident(), {})
    size = int(np.prod(shape))
    buf = pool.get(name)
    if buf is None or buf.size < size or buf.dtype != dtype:
        buf = pool[name] = np.empty(size, dtype=dtype)
    return buf[:size].reshape(shape)


def search(
    origin: np.ndarray,
    boxes: np.ndarray,
    vel: np.ndarray,
    world: WorldConfig,
    costs: np.ndarray,
    battery: float,
    capacity: float,
    charge_j: float | None,
    target: np.ndarray,
    stations: np.ndarray,
    horizon: int,
    exhaustive: bool = True,
) -> tuple[list[int], float] | None:
    """The actions (0-5 moves, 6 hover) of a safe path on the lattice through ``origin`` into the ball of
    ``world.goal_radius_m`` around ``target`` within ``horizon`` steps, and the battery it leaves; None where
    there is none.

    ``boxes`` (5, N, 1) and ``vel`` (2, N, 1) are the world's boxes and their velocities now; ``costs`` (7,) the
    energy of each action (J), ``battery`` the energy left. Where ``stations`` (K, 3) has rows, a step that ends
    within the goal radius of one refills the battery to ``capacity`` (at once where ``charge_j`` is None, else by
    ``charge_j`` per step). Of the paths, the one that leaves the most battery: with ``exhaustive``, over every
    arrival step (the least energy), else of the first arrival step (the earliest arrival). See
    :func:`_layered_search`.
    """
    if horizon < 1:
        return None
    origin = np.asarray(origin, dtype=float)
    _, lo_idx, shape, axes = lattice(origin, world)
    padded = tuple(n + 2 for n in shape)
    n = int(np.prod(padded))
    interior = np.zeros(padded, dtype=np.bool_)
    interior[1:-1, 1:-1, 1:-1] = True
    interior = interior.ravel()
    strides = np.array([padded[1] * padded[2], padded[2], 1])
    offsets = np.concatenate([DIRECTIONS @ strides, [0]]).astype(np.int64)
    r = world.goal_radius_m - MARGIN  # a node on the ball's surface may lie just outside it, summed move by move
    goal = np.zeros(n, dtype=np.bool_)
    goal[ball_nodes(axes, padded, np.asarray(target, dtype=float), r)] = True
    # The moves the simulator clips at a wall into the target's ball (the stride's full segment is tested
    # against the boxes, which covers the clipped one; replay checks the plan with the simulator's arithmetic).
    entry = np.zeros((N_KINDS, n), dtype=np.bool_)
    for d, flat in wall_entries(axes, padded, np.asarray(target, dtype=float), r, world):
        entry[d, flat] = True
    station = np.zeros(n, dtype=np.bool_)
    for c in np.asarray(stations, dtype=float).reshape(-1, 3):
        station[ball_nodes(axes, padded, c, r)] = True
    start = int(np.ravel_multi_index(tuple(int(k) for k in 1 - lo_idx), padded))  # the origin is a node
    trajectory = box_trajectory(boxes, vel, world.dt_s, world.size_m, horizon)
    ranges = blocked_ranges(axes, trajectory, world.stride_m)
    found = np.zeros(4)
    kernel = compiled(_layered_search)
    back = _buffer("back", (horizon + 1, n), np.int8)
    arrival = kernel(
        ranges, offsets, np.asarray(costs, dtype=float), interior, goal, entry, station,
        np.array(padded, dtype=np.int64), start, float(battery), float(capacity),
        -1.0 if charge_j is None else float(charge_j), bool(len(np.asarray(stations).reshape(-1, 3))), exhaustive,
        int(horizon), _buffer("left", (n,), np.float64), _buffer("next", (n,), np.float64),
        _buffer("stamp", (N_KINDS, n), np.int32), back, found,
    )  # fmt: skip
    if not arrival:
        return None
    k = int(found[2])
    actions = [k]
    node = int(found[1]) - int(offsets[k])
    for step in range(int(arrival) - 1, 0, -1):
        k = int(back[step, node])
        actions.append(k)
        node -= int(offsets[k])
    if node != start:  # the backpointers lead back to the start, or the search is wrong
        raise RuntimeError("space-time search: the path does not lead back to the start")
    actions.reverse()
    return actions, float(found[3])


def replay(
    pos: np.ndarray,
    boxes: np.ndarray,
    vel: np.ndarray,
    world: WorldConfig,
    moves: np.ndarray,
    costs: np.ndarray,
    battery: float,
    capacity: float,
    charge_j: float | None,
    target: np.ndarray,
    stations: np.ndarray,
    horizon: int,
    actions: list[int],
) -> tuple[int, int]:
    """The outcome of flying ``actions`` from ``pos`` with ``battery`` among ``boxes`` (5, N, 1) moving at ``vel``
    (2, N, 1), with the simulator's step order, tests and arithmetic (:meth:`~uavexp.sim.core.BatchSim.step`),
    and the steps it took: (:data:`SUCCESS`, :data:`COLLISION`, :data:`LOW_BATTERY` or :data:`STUCK`, steps).

    ``moves`` (7, 3) is the simulator's move table (stride included), ``costs`` (7,) the actions' energies,
    ``stations`` (K, 3) where the battery recharges, ``horizon`` the steps left before the step limit. A plan
    that runs out before its end counts as stuck.
    """
    low = np.array([0.0, 0.0, world.h_min_m])
    high = np.array([world.size_m, world.size_m, world.h_max_m])
    radius = world.goal_radius_m
    p = np.asarray(pos, dtype=float)[None].copy()
    goal = np.asarray(target, dtype=float)[None]
    stations = np.asarray(stations, dtype=float).reshape(-1, 3)
    b, v = boxes, vel
    for step, a in enumerate(actions, start=1):
        if step > horizon:
            return STUCK, step - 1
        b, v = move_boxes(b, v, world.dt_s, world.size_m)
        battery = max(battery - float(costs[a]), 0.0)
        new = np.minimum(np.maximum(p + moves[a], low), high)
        if segment_hits_boxes(p, new, b).any():
            return COLLISION, step
        d_t = goal - new
        if np.sqrt(np.einsum("ij,ij->i", d_t, d_t))[0] <= radius:
            return SUCCESS, step
        if len(stations) == 1:
            d_cs = stations - new
            in_cs = bool(np.sqrt(np.einsum("ij,ij->i", d_cs, d_cs))[0] <= radius)
        else:
            off = stations[None] - new[:, None, :]
            in_cs = bool((np.einsum("bkj,bkj->bk", off, off) <= radius * radius).any())
        if battery <= 0.0 and not in_cs:
            return LOW_BATTERY, step
        if in_cs:
            battery = capacity if charge_j is None else min(battery + charge_j, capacity)
        p = new
    return STUCK, len(actions)
