"""The UAV's move lattice of a world, as index arithmetic: its nodes, the nodes inside its boxes and near a goal.

The lattice through a point is that point plus multiples of the stride along
each axis, inside the airspace; the searches (:mod:`uavexp.sim.planner`'s
:class:`~uavexp.sim.planner.Grid`, :mod:`uavexp.sim.lazy`) pad it with one
blocked layer and number its nodes in C order.

Example:
    >>> import numpy as np
    >>> from uavexp.sim.config import WorldConfig
    >>> origin, lo_idx, shape, axes = lattice(np.array([100.0, 100.0, 50.0]), WorldConfig())
    >>> lo_idx.tolist(), shape  # 10 strides down to x = y = 0, 5 down to h_min = 0
    ([-10, -10, -5], (101, 101, 17))
"""

from __future__ import annotations

import numpy as np

from uavexp.sim.config import WorldConfig

#: A lattice: its origin, the index of its lowest node along each axis, its node counts, its node coordinates.
Lattice = tuple[np.ndarray, np.ndarray, tuple[int, int, int], list[np.ndarray]]


def lattice(origin: np.ndarray, world: WorldConfig) -> Lattice:
    """The move lattice through ``origin``: the origin (float), the index of the lowest node along each axis
    (<= 0), the node count along each axis and the nodes' coordinates along each axis (:class:`Grid`)."""
    s = world.stride_m
    origin = np.asarray(origin, dtype=float)
    low = np.array([0.0, 0.0, world.h_min_m])
    high = np.array([world.size_m, world.size_m, world.h_max_m])
    lo_idx = -np.floor((origin - low) / s + 1e-9).astype(int)
    hi_idx = np.floor((high - origin) / s + 1e-9).astype(int)
    shape = tuple(int(n) for n in hi_idx - lo_idx + 1)
    axes = [origin[d] + s * np.arange(lo_idx[d], hi_idx[d] + 1) for d in range(3)]
    return origin, lo_idx, (shape[0], shape[1], shape[2]), axes


def box_ranges(axes: list[np.ndarray], cols: np.ndarray) -> np.ndarray:
    """The nodes inside each box of ``cols`` ((5, N, 1) columns), as padded index ranges (K, 5) int64
    ``[x0, x1, y0, y1, z1]`` (x0 <= x < x1, y0 <= y < y1, 1 <= z < z1), the boxes without a node left out:
    the closed footprint and open roof of :func:`~uavexp.sim.geometry.points_in_boxes`. The axes are sorted, so
    ``searchsorted`` finds each range (3 calls per axis for all the boxes, against 3 ``flatnonzero`` per box)."""
    ax, ay, az = axes
    x0, y0, x1, y1, h = cols[:, :, 0]
    ranges = np.stack(
        [
            np.searchsorted(ax, x0, "left"),
            np.searchsorted(ax, x1, "right"),
            np.searchsorted(ay, y0, "left"),
            np.searchsorted(ay, y1, "right"),
            np.searchsorted(az, h, "left"),
        ],
        axis=1,
    )
    ranges += 1  # the padding
    keep = (ranges[:, 1] > ranges[:, 0]) & (ranges[:, 3] > ranges[:, 2]) & (ranges[:, 4] > 1)
    return ranges[keep].astype(np.int64)


def thin_boxes(axes: list[np.ndarray], cols: np.ndarray, stride: float) -> np.ndarray:
    """The boxes of ``cols`` thinner than ``stride`` in x or y that reach above the lowest nodes, (5, K, 1)
    columns: they can lie between two free nodes and forbid the move (:attr:`Grid.allowed`)."""
    x0, y0, x1, y1, h = cols[:, :, 0]
    thin = (h > axes[2][0]) & ((x1 - x0 < stride) | (y1 - y0 < stride))
    return np.ascontiguousarray(cols[:, thin, :1], dtype=float)


def ball_nodes(axes: list[np.ndarray], padded: tuple[int, ...], centre: np.ndarray, radius: float) -> np.ndarray:
    """The nodes within ``radius`` of ``centre``, free or not (flat indices, ascending): :meth:`Grid.goal_nodes`
    before its free test."""
    sel = [np.flatnonzero(np.abs(axes[d] - centre[d]) <= radius) for d in range(3)]
    ix, iy, iz = np.meshgrid(*sel, indexing="ij")
    pts = np.stack([axes[0][ix], axes[1][iy], axes[2][iz]], axis=-1).reshape(-1, 3)
    flat = np.ravel_multi_index((ix.ravel() + 1, iy.ravel() + 1, iz.ravel() + 1), padded)
    return flat[np.linalg.norm(pts - centre, axis=1) <= radius]


#: Unit moves of the six move actions, in the order of ``uavexp.sim.core.MOVES``: up, down, +x, −x, +y, −y.
DIRECTIONS = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])


def wall_entries(
    axes: list[np.ndarray], padded: tuple[int, ...], centre: np.ndarray, radius: float, world: WorldConfig
) -> list[tuple[int, np.ndarray]]:
    """The goal's entries through the airspace's walls, boxes aside: per move direction d (of
    :data:`DIRECTIONS`), the nodes of the lattice's last layer toward that wall (flat indices, free or not)
    from which move d, clipped at the wall as the simulator clips every move, ends within ``radius`` of
    ``centre``; directions without such nodes are left out, as are walls the lattice lies on (no move is
    clipped there). The searches add their own box tests (:meth:`uavexp.sim.planner.Grid.wall_entries`)."""
    low = np.array([0.0, 0.0, world.h_min_m])
    high = np.array([world.size_m, world.size_m, world.h_max_m])
    centre = np.asarray(centre, dtype=float)
    out: list[tuple[int, np.ndarray]] = []
    for d, unit in enumerate(DIRECTIONS):
        k = int(np.flatnonzero(unit)[0])
        last = len(axes[k]) - 1 if unit[k] > 0 else 0
        wall = high[k] if unit[k] > 0 else low[k]
        if abs(axes[k][last] - wall) < 1e-9 or abs(wall - centre[k]) > radius:
            continue
        sel = [np.flatnonzero(np.abs(axes[a] - centre[a]) <= radius) for a in range(3)]
        sel[k] = np.array([last])
        ix, iy, iz = (g.ravel() for g in np.meshgrid(*sel, indexing="ij"))
        ends = np.stack([axes[0][ix], axes[1][iy], axes[2][iz]], axis=-1)
        ends[:, k] = wall
        keep = np.linalg.norm(ends - centre, axis=1) <= radius
        if keep.any():
            out.append((d, np.ravel_multi_index((ix[keep] + 1, iy[keep] + 1, iz[keep] + 1), padded)))
    return out
