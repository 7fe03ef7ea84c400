"""Batched geometry against independent references: closed boxes with an open roof."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import as_boxes, assert_sensors_match_reference, ref_axis_segment_hits, ref_inside
from hypothesis import given, settings
from hypothesis import strategies as st

from uavexp.sim.config import WorldConfig
from uavexp.sim.geometry import (
    PAD_HEIGHT,
    columns,
    points_in_boxes,
    ray_directions,
    ray_distances,
    segment_hits_boxes,
    to_boxes,
)
from uavexp.sim.world import sample_obstacles

WALL = np.array([[100.0, 0.0, 4.0, 1000.0, 50.0]])  # x in [100, 104], 50 m tall


def _cols(obstacles):
    return columns(to_boxes(obstacles)[None])


def _hits(p0, p1, obstacles=WALL):
    return bool(segment_hits_boxes(np.array([p0], float), np.array([p1], float), _cols(obstacles)).any())


def test_to_boxes_and_columns_layout():
    obstacles = np.array([[1.0, 2.0, 3.0, 4.0, 5.0], [10.0, 20.0, 30.0, 40.0, 50.0]])
    boxes = to_boxes(obstacles)
    np.testing.assert_array_equal(boxes, [[1, 2, 4, 6, 5], [10, 20, 40, 60, 50]])
    cols = columns(np.stack([boxes, boxes[::-1]]))  # (B=2, N=2, 5) -> (5, N, B)
    assert cols.shape == (5, 2, 2)
    assert cols.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(cols[:, 0, 0], boxes[0])
    np.testing.assert_array_equal(cols[:, 0, 1], boxes[1])
    assert obstacles[0, 2] == 3.0  # input not modified


def test_segment_through_thin_wall_hits():
    assert _hits([95, 10, 20], [105, 10, 20])
    assert _hits([105, 10, 20], [95, 10, 20])


def test_segment_over_the_wall_and_at_roof_height():
    assert not _hits([95, 10, 60], [105, 10, 60])
    assert not _hits([95, 10, 50], [105, 10, 50])  # exactly at the roof: flies over
    assert _hits([95, 10, 49.999], [105, 10, 49.999])


def test_segment_ending_on_the_roof_does_not_hit_but_going_below_does():
    assert not _hits([102, 10, 60], [102, 10, 50])
    assert _hits([102, 10, 60], [102, 10, 40])
    assert _hits([102, 10, 50], [102, 10, 40])


def test_closed_faces_touch():
    assert _hits([90, 10, 20], [100, 10, 20])  # ends on the face x = x_min
    assert _hits([114, 10, 20], [104, 10, 20])  # ends on the face x = x_max
    assert not _hits([90, 10, 20], [99.999, 10, 20])
    box = np.array([[100.0, 100.0, 50.0, 50.0, 50.0]])
    assert _hits([90, 150, 20], [110, 150, 20], box)  # along the face y = y_max
    assert not _hits([90, 150.001, 20], [110, 150.001, 20], box)


def test_segment_clipping_a_corner():
    box = np.array([[100.0, 100.0, 4.0, 4.0, 50.0]])
    assert _hits([95, 95, 20], [105, 105, 20], box)  # diagonal through the corner region
    assert _hits([95, 105.1, 20], [105.1, 95, 20], box)  # clips a 0.1 m sliver of the corner
    assert not _hits([95, 104.9, 20], [104.9, 95, 20], box)  # passes beside the corner


def test_degenerate_segment_is_a_point_test():
    assert _hits([102, 10, 20], [102, 10, 20])
    assert not _hits([99, 10, 20], [99, 10, 20])
    assert not _hits([102, 10, 50], [102, 10, 50])


def test_padding_boxes_never_hit_or_block():
    cols = np.zeros((5, 3, 1))
    cols[4] = PAD_HEIGHT
    p = np.array([[0.0, 0.0, 0.0]])
    assert not segment_hits_boxes(p, p + np.array([[10.0, 0.0, 0.0]]), cols).any()
    assert not points_in_boxes(p, cols).any()
    np.testing.assert_array_equal(ray_distances(p, ray_directions(16), cols, 100.0), np.full((1, 16), 100.0))


def test_points_in_boxes_semantics():
    cols = _cols(WALL)
    pts = np.array(
        [[100, 5, 0], [104, 5, 49.99], [102, 0, 10], [102, 1000, 10], [102, 5, 50], [99.99, 5, 10], [104.01, 5, 1]],
        dtype=float,
    )
    got = points_in_boxes(pts, np.repeat(cols, len(pts), axis=2))[0]
    np.testing.assert_array_equal(got, [True, True, True, True, False, False, False])


def test_ray_directions():
    d = ray_directions(16)
    assert d.shape == (16, 2)
    for i in range(16):
        a = math.radians(22.5 * i)
        np.testing.assert_allclose(d[i], [math.cos(a), math.sin(a)], atol=1e-12)


def test_ray_distances_simple_cases():
    box = np.array([[120.0, 80.0, 40.0, 40.0, 50.0]])  # x in [120, 160], y in [80, 120]
    cols = _cols(box)
    r = ray_distances(np.array([[100.0, 100.0, 20.0]]), ray_directions(16), cols, 100.0)[0]
    assert r[0] == pytest.approx(20.0)
    assert r[1] == pytest.approx(20.0 / math.cos(math.radians(22.5)))
    assert r[15] == pytest.approx(20.0 / math.cos(math.radians(22.5)))
    assert r[4] == 100.0 and r[8] == 100.0 and r[12] == 100.0
    # a box no taller than the UAV does not block
    r = ray_distances(np.array([[100.0, 100.0, 50.0]]), ray_directions(16), cols, 100.0)[0]
    np.testing.assert_array_equal(r, np.full(16, 100.0))
    # beyond the cap
    r = ray_distances(np.array([[0.0, 100.0, 20.0]]), ray_directions(16), cols, 100.0)[0]
    assert r[0] == 100.0
    r = ray_distances(np.array([[0.0, 100.0, 20.0]]), ray_directions(16), cols, 150.0)[0]
    assert r[0] == pytest.approx(120.0)


def test_ray_distances_no_boxes():
    cols = np.zeros((5, 0, 3))
    r = ray_distances(np.zeros((3, 3)), ray_directions(16), cols, 100.0)
    np.testing.assert_array_equal(r, np.full((3, 16), 100.0))


@pytest.mark.parametrize("n_rays", [16, 7, 8])
def test_ray_distances_match_brute_force(n_rays):
    """Random boxes in a small, dense world; odd ray counts exercise the no-mirror branch."""
    rng = np.random.default_rng(n_rays)
    world = WorldConfig(size_m=300.0, n_obstacles=12, obstacle_size_min_m=10.0, obstacle_size_max_m=60.0)
    origins, all_boxes = [], []
    for _ in range(30):
        obstacles = sample_obstacles(rng, world, int(rng.integers(0, 13)))
        boxes = as_boxes(obstacles)
        while True:
            p = rng.uniform([0, 0, 0], [300, 300, 160])
            if not ref_inside(boxes, p):
                break
        origins.append(p)
        all_boxes.append(boxes)
    n = max(len(b) for b in all_boxes)
    padded = np.zeros((len(all_boxes), n, 5))
    padded[:, :, 4] = PAD_HEIGHT
    for k, b in enumerate(all_boxes):
        padded[k, : len(b)] = b
    got = ray_distances(np.array(origins), ray_directions(n_rays), columns(padded), 100.0)
    assert got.shape == (len(origins), n_rays)
    hits = 0
    for k in range(len(origins)):
        assert_sensors_match_reference(got[k], all_boxes[k], origins[k], n_rays=n_rays)
        hits += int((got[k] < 100.0).sum())
    assert hits > 20  # the test saw real obstacles


_coord = st.floats(0.0, 300.0, allow_nan=False)
_near = st.floats(0.0, 150.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0, 250), st.floats(0, 250), st.floats(1, 50), st.floats(1, 50), st.floats(1, 160)).map(
            list
        ),
        min_size=0,
        max_size=6,
    ),
    st.tuples(_coord, _coord, st.floats(0.0, 160.0)),
    st.integers(0, 5),
    st.one_of(st.just(0.0), st.just(10.0), st.floats(1e-6, 30.0)),
)
def test_axis_segments_match_exact_reference(obstacles, p0, axis, length):
    """Axis-aligned moves (the simulator's only kind) against the exact interval test."""
    p0 = np.array(p0)
    p1 = p0 + np.eye(3)[axis // 2] * (length if axis % 2 == 0 else -length)
    boxes = as_boxes(obstacles) if obstacles else np.zeros((0, 5))
    got = bool(segment_hits_boxes(p0[None], p1[None], _cols(obstacles)).any()) if obstacles else False
    # faces are closed with a tolerance of about 1e-9 m: decide only cases clear of that
    inner, outer = ref_axis_segment_hits(boxes, p0, p1, pad=-1e-6), ref_axis_segment_hits(boxes, p0, p1, pad=1e-6)
    assert got == ref_axis_segment_hits(boxes, p0, p1) or inner != outer
    if inner == outer:
        assert got == inner


@settings(max_examples=100, deadline=None)
@given(
    st.tuples(st.floats(20, 80), st.floats(20, 80), st.floats(5, 40), st.floats(5, 40), st.floats(5, 100)),
    st.tuples(_near, _near, st.floats(0.0, 120.0)),
    st.tuples(_near, _near, st.floats(0.0, 120.0)),
)
def test_general_segments_match_sampling(obstacle, p0, p1):
    """Any segment: fine sampling never finds a point inside a box the slab test missed."""
    boxes = as_boxes([list(obstacle)])
    p0, p1 = np.array(p0), np.array(p1)
    got = _hits(p0, p1, [list(obstacle)])
    t = np.linspace(0.0, 1.0, 4001)
    pts = p0[None] + t[:, None] * (p1 - p0)[None]
    b = boxes[0]
    inside = (pts[:, 0] >= b[0]) & (pts[:, 0] <= b[2]) & (pts[:, 1] >= b[1]) & (pts[:, 1] <= b[3]) & (pts[:, 2] < b[4])
    if inside.any():
        assert got
    if got and not inside.any():
        # only a sliver thinner than the sampling step may be missed by the reference
        step = np.linalg.norm(p1 - p0) / 4000
        dx = np.maximum(np.maximum(b[0] - pts[:, 0], pts[:, 0] - b[2]), 0)
        dy = np.maximum(np.maximum(b[1] - pts[:, 1], pts[:, 1] - b[3]), 0)
        dz = np.maximum(pts[:, 2] - b[4], 0)
        assert np.min(np.maximum(np.maximum(dx, dy), dz)) <= step + 1e-6


def _ray_distances_before(origins, directions, cols, r_max):
    """ray_distances as it was before it shared its slab arithmetic with the segment test (the reference)."""
    n_rays = directions.shape[0]
    n, b = cols.shape[1], cols.shape[2]
    if n == 0:
        return np.full((b, n_rays), float(r_max))
    half = n_rays // 2 if n_rays % 2 == 0 else n_rays
    inv = 1.0 / np.where(directions[:half] == 0.0, 1e-300, directions[:half])
    ix, iy = inv[:, 0, None], inv[:, 1, None]
    ox, oy = origins[:, 0], origins[:, 1]
    x0 = (cols[0] - (ox + 1e-9))[:, None, :] * ix
    x1 = (cols[2] - (ox - 1e-9))[:, None, :] * ix
    y0 = (cols[1] - (oy + 1e-9))[:, None, :] * iy
    y1 = (cols[3] - (oy - 1e-9))[:, None, :] * iy
    near = np.maximum(np.minimum(x0, x1), np.minimum(y0, y1))
    far = np.minimum(np.maximum(x0, x1), np.maximum(y0, y1))
    shorter = (cols[4] <= origins[:, 2])[:, None, :]
    fwd = np.maximum(near, 0.0)
    np.copyto(fwd, r_max, where=(far < fwd) | shorter)
    out = fwd.min(axis=0)
    if half != n_rays:
        bwd = np.maximum(-far, 0.0)
        np.copyto(bwd, r_max, where=(-near < bwd) | shorter)
        out = np.concatenate([out, bwd.min(axis=0)], axis=0)
    return np.ascontiguousarray(np.minimum(out, r_max).T)


@pytest.mark.parametrize("b", [64, 400])  # one slab array, and two passes (FUSED_MAX)
@pytest.mark.parametrize("n_rays", [16, 7, 2])
@pytest.mark.parametrize("n_boxes", [0, 1, 6])
def test_sensors_and_touches_equal_the_ray_and_segment_functions_bit_for_bit(n_rays, n_boxes, b):
    from uavexp.sim.core import MOVES
    from uavexp.sim.geometry import ray_inverse, sensors_and_touches

    rng = np.random.default_rng(n_rays * 10 + n_boxes)
    # Integer coordinates put many origins exactly on faces, edges and roofs, where EPS decides.
    parts = [
        rng.integers(0, 80, (b, n_boxes, 2)),
        rng.integers(1, 30, (b, n_boxes, 2)),
        rng.integers(1, 40, (b, n_boxes, 1)),
    ]
    obstacles = np.concatenate(parts, axis=-1).astype(float)
    cols = columns(np.stack([to_boxes(o) for o in obstacles])) if n_boxes else np.zeros((5, 0, b))
    origins = rng.integers(0, 100, (b, 3)).astype(float)
    if n_boxes:  # half of the worlds start on, or a stride or half a stride before, a face of their first box
        h = b // 2
        origins[:h, 0] = obstacles[:h, 0, 0] - rng.choice([0.0, 5.0, 10.0], h)
        origins[:h, 1] = obstacles[:h, 0, 1] + rng.choice([0.0, 1.0], h)
        origins[:h, 2] = np.minimum(obstacles[:h, 0, 4], rng.integers(0, 40, h))
    origins[::3] += rng.uniform(-1e-9, 1e-9, origins[::3].shape) * rng.integers(0, 2, (len(origins[::3]), 1))
    low, high = np.zeros(3), np.full(3, 100.0)
    ends = np.minimum(np.maximum(origins[:, None, :] + MOVES[None] * 10.0, low), high).transpose(1, 0, 2)
    ends = np.concatenate([ends, rng.uniform(0, 100, (3, b, 3))])  # and some oblique segments
    directions = ray_directions(n_rays)
    expected_rays = _ray_distances_before(origins, directions, cols, 30.0)
    expected_touch = segment_hits_boxes(np.broadcast_to(origins, ends.shape), ends, cols).any(axis=0)
    for inv in (None, ray_inverse(directions)):
        rays, touch = sensors_and_touches(origins, directions, cols, 30.0, ends, inv)
        np.testing.assert_array_equal(rays, expected_rays)
        np.testing.assert_array_equal(touch, expected_touch)
        np.testing.assert_array_equal(ray_distances(origins, directions, cols, 30.0, inv), expected_rays)
        assert sensors_and_touches(origins, directions, cols, 30.0, None, inv)[1] is None
    np.testing.assert_array_equal(segment_hits_boxes(origins, ends, cols), segment_hits_boxes(
        np.broadcast_to(origins, ends.shape), ends, cols))  # fmt: skip
    assert n_boxes == 0 or 0 < expected_touch.sum() < expected_touch.size
