"""Batched geometry: segment-versus-box collision, horizontal ray sensors, points in boxes, moving boxes.

Boxes stand on the ground. A batch of boxes is stored column-wise, an array of
shape (5, N, B): ``x_min, y_min, x_max, y_max, height``, each a contiguous
(N, B) array, so that the batch is the fast axis and reductions over boxes run
over the outer axis (numpy is several times faster that way). A box is closed except for its roof: a UAV
exactly at roof height flies over it. Padding entries (worlds with fewer
boxes) have ``height = PAD_HEIGHT``, below the ground, so they never collide
or block.

Example:
    >>> import numpy as np
    >>> wall = columns(np.array([[[100.0, 0.0, 104.0, 1000.0, 50.0]]]))  # 4 m thick, 50 m tall
    >>> p0, p1 = np.array([[95.0, 10.0, 20.0]]), np.array([[105.0, 10.0, 20.0]])
    >>> bool(segment_hits_boxes(p0, p1, wall)[0, 0])
    True
    >>> bool(segment_hits_boxes(p0 + [0, 0, 40], p1 + [0, 0, 40], wall)[0, 0])  # over the roof
    False
"""

from __future__ import annotations

from typing import cast

import numpy as np

PAD_HEIGHT = -1.0
#: Replaces an exact 0 direction component: its slab becomes (-huge, +huge)
#: when the origin is inside it and empty otherwise, with no inf·0 = NaN.
_TINY = 1e-300
#: Footprints are widened by this much in the slab tests, so that a segment or
#: ray lying exactly on a face (a 0 direction component) still counts as
#: touching the closed box.
EPS = 1e-9
#: :func:`sensors_and_touches` shares one slab array between rays and segments up to this many entries
#: (boxes x (rays + segments) x worlds), and computes them apart beyond (where one array no longer pays).
FUSED_MAX = 1 << 14


def to_boxes(obstacles: np.ndarray) -> np.ndarray:
    """Convert ``[x_min, y_min, length_x, width_y, height]`` rows into ``[x_min, y_min, x_max, y_max, height]``."""
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 5)
    boxes = obstacles.copy()
    boxes[:, 2] = obstacles[:, 0] + obstacles[:, 2]
    boxes[:, 3] = obstacles[:, 1] + obstacles[:, 3]
    return boxes


def columns(boxes: np.ndarray) -> np.ndarray:
    """(B, N, 5) box rows -> the (5, N, B) column layout the functions here take."""
    return np.ascontiguousarray(np.transpose(np.asarray(boxes, dtype=float), (2, 1, 0)))


def points_in_boxes(points: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(B, 3) points versus (5, N, B) boxes -> (N, B): inside the closed footprint and below the roof."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return (x >= cols[0]) & (x <= cols[2]) & (y >= cols[1]) & (y <= cols[3]) & (z < cols[4])


def segment_hits_boxes(p0: np.ndarray, p1: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Whether each segment p0[b]→p1[b] touches each box: (B, 3), (B, 3), (5, N, B) -> (N, B).

    Several segments per world at once: (K, B, 3) endpoints give (N, K, B)
    (either end may be (B, 3), shared by the world's K segments).
    A slab test in the ground plane gives the part t ∈ [t_enter, t_exit] ⊂ [0, 1]
    of the segment above the closed footprint; the segment hits the box if it
    is below the roof somewhere on that part (z is linear in t: check the ends).
    """
    if max(p0.ndim, p1.ndim) == 3:
        cols = cols[:, :, None, :]
    d = p1 - p0
    # Sub-picometre components count as 0 (1/d would overflow).
    inv = 1.0 / np.where(np.abs(d) < 1e-12, _TINY, d)
    ox, oy, oz = p0[..., 0], p0[..., 1], p0[..., 2]
    ix, iy = inv[..., 0], inv[..., 1]
    x0 = (cols[0] - (ox + EPS)) * ix
    x1 = (cols[2] - (ox - EPS)) * ix
    y0 = (cols[1] - (oy + EPS)) * iy
    y1 = (cols[3] - (oy - EPS)) * iy
    t_enter = np.maximum(np.maximum(np.minimum(x0, x1), np.minimum(y0, y1)), 0.0)
    t_exit = np.minimum(np.minimum(np.maximum(x0, x1), np.maximum(y0, y1)), 1.0)
    dz = d[..., 2]
    z_low = oz + np.minimum(np.minimum(t_enter, 1.0) * dz, np.maximum(t_exit, 0.0) * dz)
    return (t_enter <= t_exit) & (z_low < cols[4])


def ray_directions(n_rays: int) -> np.ndarray:
    """(R, 2) unit vectors; ray i points at i·360°/R counter-clockwise from +x."""
    angles = np.arange(n_rays) * (2.0 * np.pi / n_rays)
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def ray_inverse(directions: np.ndarray) -> np.ndarray:
    """The (H, 2) inverse components of the rays whose slabs :func:`ray_distances` computes (H = R/2 when R is
    even, else R), 0 components replaced by the tiny number; pass it as ``inv`` to skip its computation."""
    n_rays = directions.shape[0]
    half = n_rays // 2 if n_rays % 2 == 0 else n_rays
    return 1.0 / np.where(directions[:half] == 0.0, _TINY, directions[:half])


def ray_distances(
    origins: np.ndarray, directions: np.ndarray, cols: np.ndarray, r_max: float, inv: np.ndarray | None = None
) -> np.ndarray:
    """Horizontal range readings: (B, 3) origins, (R, 2) directions, (5, N, B) boxes -> (B, R).

    Each reading is the distance along the ray, at the origin's altitude, to the
    nearest box taller than the origin, capped at ``r_max``. When R is even, ray
    i + R/2 is ray i reversed, and its slab interval is the negated interval of
    ray i: the slab arithmetic runs for half of the rays only. ``inv`` is
    :func:`ray_inverse` of the directions, when the caller keeps it.
    """
    return sensors_and_touches(origins, directions, cols, r_max, None, inv)[0]


def sensors_and_touches(
    origins: np.ndarray,
    directions: np.ndarray,
    cols: np.ndarray,
    r_max: float,
    ends: np.ndarray | None,
    inv: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`ray_distances` from the origins and, for segments from the origins to ``ends`` (K, B, 3),
    ``segment_hits_boxes(origins, ends, cols).any(axis=0)`` (K, B): whether each touches a box.

    The two share the slab arithmetic (the footprint offsets from the origins, the slab intervals of rays
    and segments in one array): the same operations on the same numbers as the two functions, in fewer
    numpy calls. With ``ends`` None only the readings are computed (and None returned for the touches).
    """
    n_rays = directions.shape[0]
    n, b = cols.shape[1], cols.shape[2]
    half = n_rays // 2 if n_rays % 2 == 0 else n_rays
    k = 0 if ends is None else ends.shape[0]
    if n == 0:
        return np.full((b, n_rays), float(r_max)), (None if ends is None else np.zeros((k, b), dtype=bool))
    if inv is None:
        inv = ray_inverse(directions)  # (H, 2)
    if ends is not None and n * (half + k) * b > FUSED_MAX:
        # Large batches: two passes over smaller temporaries (which stay in cache) beat one over a big one.
        rays = sensors_and_touches(origins, directions, cols, r_max, None, inv)[0]
        # numpy's stubs type .any(axis=0) as bool | array; on the (N, K, B) hits it is the (K, B) array.
        return rays, cast(np.ndarray, segment_hits_boxes(origins, ends, cols).any(axis=0))
    ox, oy, oz = origins[:, 0], origins[:, 1], origins[:, 2]
    if ends is None:
        ix, iy = inv[:, 0, None], inv[:, 1, None]
    else:
        d = ends - origins
        # Sub-picometre components count as 0 (1/d would overflow), as in segment_hits_boxes.
        inv_seg = 1.0 / np.where(np.abs(d) < 1e-12, _TINY, d)  # (K, B, 3)
        both = np.empty((2, half + k, b))  # x and y inverse components: the H rays, then the K segments
        both[:, :half] = inv.T[:, :, None]
        both[:, half:] = inv_seg[..., :2].transpose(2, 0, 1)
        ix, iy = both[0], both[1]
    x0 = (cols[0] - (ox + EPS))[:, None, :] * ix  # (N, H + K, B)
    x1 = (cols[2] - (ox - EPS))[:, None, :] * ix
    y0 = (cols[1] - (oy + EPS))[:, None, :] * iy
    y1 = (cols[3] - (oy - EPS))[:, None, :] * iy
    near = np.maximum(np.minimum(x0, x1), np.minimum(y0, y1))
    far = np.minimum(np.maximum(x0, x1), np.maximum(y0, y1))
    touches = None
    if ends is not None:
        # Segments: the part t in [max(near, 0), min(far, 1)] above the footprint; below the roof there?
        t_enter = np.maximum(near[:, half:], 0.0)
        t_exit = np.minimum(far[:, half:], 1.0)
        dz = d[..., 2]
        z_low = oz + np.minimum(np.minimum(t_enter, 1.0) * dz, np.maximum(t_exit, 0.0) * dz)
        touches = np.logical_or.reduce((t_enter <= t_exit) & (z_low < cols[4][:, None, :]), axis=0)  # .any(axis=0)
        near, far = near[:, :half], far[:, :half]
    shorter = (cols[4] <= oz)[:, None, :]  # (N, 1, B): cannot block
    out = np.empty((n_rays, b))
    # Forward ray: entry at max(near, 0), a hit if far >= that.
    fwd = np.maximum(near, 0.0)
    np.copyto(fwd, r_max, where=(far < fwd) | shorter)
    np.minimum.reduce(fwd, axis=0, out=out[:half])  # np.min, without its Python wrapper
    if half != n_rays:
        # Reversed ray: near' = -far, far' = -near.
        bwd = np.maximum(-far, 0.0)
        np.copyto(bwd, r_max, where=(-near < bwd) | shorter)
        np.minimum.reduce(bwd, axis=0, out=out[half:])
    # Row-major (B, R), so that sums over a world's rays add in the same order whatever B is.
    return np.ascontiguousarray(np.minimum(out, r_max, out=out).T), touches


def move_boxes(boxes: np.ndarray, velocities: np.ndarray, dt: float, size: float) -> tuple[np.ndarray, np.ndarray]:
    """The boxes (5, N, B) after ``dt`` at horizontal velocities (2, N, B), reflecting off the map's sides.

    A box whose footprint would cross a side is mirrored back by its overshoot and that velocity component
    flips, axis by axis. Returns new arrays (the inputs are not changed).

    Example:
        >>> boxes = np.array([10.0, 0.0, 30.0, 20.0, 50.0]).reshape(5, 1, 1)  # x 10-30 m
        >>> moved, vel = move_boxes(boxes, np.array([-15.0, 0.0]).reshape(2, 1, 1), 1.0, 1000.0)
        >>> moved[[0, 2], 0, 0].tolist(), vel[:, 0, 0].tolist()  # 5 m past x = 0, mirrored to x = 5
        ([5.0, 25.0], [15.0, 0.0])
    """
    out = boxes.copy()
    vel = velocities.copy()
    for axis in (0, 1):
        lo, hi = out[axis] + vel[axis] * dt, out[axis + 2] + vel[axis] * dt
        below, above = lo < 0.0, hi > size
        shift = np.where(below, -2.0 * lo, 0.0) + np.where(above, -2.0 * (hi - size), 0.0)
        out[axis], out[axis + 2] = lo + shift, hi + shift
        vel[axis] = np.where(below | above, -vel[axis], vel[axis])
    return out, vel
