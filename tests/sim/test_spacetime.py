"""The space-time search among moving boxes: its blocked moves are the simulator's collision test, it is exact
against a brute-force search on small worlds, and its paths replay without collision."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavexp.sim.config import WorldConfig
from uavexp.sim.core import MOVES
from uavexp.sim.geometry import move_boxes, segment_hits_boxes
from uavexp.sim.lattice import lattice
from uavexp.sim.spacetime import SUCCESS, blocked_ranges, box_trajectory, replay, search

SMALL = WorldConfig(
    size_m=120.0, h_max_m=30.0, n_obstacles=3, obstacle_size_max_m=50.0, obstacle_height_max_m=30.0, goal_radius_m=10.0
)


def _random_boxes(rng: np.random.Generator, world: WorldConfig, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(5, n, 1) boxes of random float corners and (2, n, 1) velocities of up to 5 m/s."""
    size = world.size_m
    x0 = rng.uniform(0, size * 0.8, n)
    y0 = rng.uniform(0, size * 0.8, n)
    w = rng.uniform(5.0, size * 0.3, n)
    d = rng.uniform(5.0, size * 0.3, n)
    h = rng.uniform(5.0, world.h_max_m * 1.3, n)
    boxes = np.stack([x0, y0, np.minimum(x0 + w, size), np.minimum(y0 + d, size), h])[:, :, None]
    vel = rng.uniform(-5.0, 5.0, (2, n, 1))
    return boxes, vel


def test_the_blocked_ranges_are_the_simulators_segment_test():
    rng = np.random.default_rng(3)
    world = dataclasses.replace(SMALL, size_m=200.0)
    origin = np.array([13.37, 21.5, 4.25])
    _, _, shape, axes = lattice(origin, world)
    padded = tuple(n + 2 for n in shape)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    idx = np.stack(np.meshgrid(*(np.arange(n) + 1 for n in shape), indexing="ij"), axis=-1).reshape(-1, 3)
    moves = MOVES * world.stride_m
    for _ in range(5):
        boxes, vel = _random_boxes(rng, world, 4)
        trajectory = box_trajectory(boxes, vel, world.dt_s, world.size_m, 3)
        ranges = blocked_ranges(axes, trajectory, world.stride_m)
        for t in range(4):
            cols = trajectory[t][:, :, None]
            for k in range(len(MOVES)):
                exact = segment_hits_boxes(grid, grid + moves[k], np.repeat(cols, len(grid), axis=2)).any(axis=0)
                blocked = np.zeros(padded, dtype=bool)
                for x0, x1, y0, y1, z0, z1 in ranges[t, :, k]:
                    blocked[x0:x1, y0:y1, z0:z1] = True
                np.testing.assert_array_equal(blocked[idx[:, 0], idx[:, 1], idx[:, 2]], exact)


def _brute_force(origin, boxes, vel, world, costs, battery, target, horizon):
    """The most battery left at the target within ``horizon`` steps: every (node, step) state, each move clipped
    to the airspace as the simulator clips it and tested with segment_hits_boxes on the boxes of its step (a
    clipped move off the lattice counts only where it arrives); None where the target is out of reach."""
    axes = lattice(origin, world)[3]
    moves = (MOVES * world.stride_m)[:, None, :]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    index = {tuple(np.round(p, 6)): j for j, p in enumerate(nodes)}
    states = {index[tuple(np.round(origin, 6))]: battery}
    b, v = boxes, vel
    best = None
    for _ in range(horizon):
        b, v = move_boxes(b, v, world.dt_s, world.size_m)
        here = np.array(list(states))
        pts = nodes[here]
        low, high = np.array([0.0, 0.0, world.h_min_m]), np.array([world.size_m, world.size_m, world.h_max_m])
        ends = np.clip(pts[None] + moves, low, high)  # (7, K, 3)
        hits = segment_hits_boxes(pts[None], ends, np.repeat(b, len(pts), axis=2)).any(axis=0)  # (7, K)
        nxt: dict[int, float] = {}
        for k in range(len(MOVES)):
            for j, node in enumerate(here):
                key = tuple(np.round(ends[k, j], 6))
                if hits[k, j]:
                    continue
                after = states[int(node)] - costs[k]
                if np.linalg.norm(ends[k, j] - target) <= world.goal_radius_m:
                    best = after if best is None else max(best, after)
                    continue
                if key not in index:
                    continue
                if after > 0:
                    nxt[index[key]] = max(nxt.get(index[key], -1.0), after)
        states = nxt
        if not states:
            break
    return best


@pytest.mark.parametrize("hover_j", [13.0, 3.0])  # dearer than a move (the paper's rotor), or cheaper
@pytest.mark.parametrize("seed", range(10))
def test_the_search_is_exact_against_a_brute_force_search(seed, hover_j):
    rng = np.random.default_rng(seed)
    world = SMALL
    boxes, vel = _random_boxes(rng, world, 5)
    boxes[4] = np.maximum(boxes[4], world.h_max_m + 5.0)  # no flying over: the boxes must be dodged in time
    origin = np.array([rng.uniform(0, 30), rng.uniform(0, 30), 10.0])
    target = origin + np.array([80.3, 69.8, 0.0])  # no node on the goal ball's surface
    costs = np.array([12.0, 10.0, 10.0, 10.0, 10.0, 10.0, hover_j])
    battery, horizon = 250.0, 60  # 14 moves at least, 25 at most
    found = search(origin, boxes, vel, world, costs, battery, 1e9, None, target, np.zeros((0, 3)), horizon)
    expected = _brute_force(origin, boxes, vel, world, costs, battery, target, horizon)
    assert (found is None) == (expected is None)
    if found is not None:
        assert found[1] == pytest.approx(expected)
        outcome, steps = replay(origin, boxes, vel, world, MOVES * world.stride_m, costs, battery, 1e9, None,
                                target, np.zeros((0, 3)), horizon, found[0])  # fmt: skip
        assert outcome == SUCCESS and steps == len(found[0])
        assert sum(costs[a] for a in found[0]) == pytest.approx(battery - found[1])


@pytest.mark.parametrize("seed", range(4))
def test_a_target_beyond_the_lattice_s_last_layer_is_reached_by_the_move_clipped_at_the_wall(seed):
    # The lattice's last x lies 7.1-9.9 m short of the target's, 5 m off it in y and z: no node within 10 m,
    # and the +x move clipped at x = 120 ends 7.1 m from it. The brute force clips moves as the simulator does.
    rng = np.random.default_rng(seed)
    world = SMALL
    boxes, vel = _random_boxes(rng, world, 3)
    boxes[4] = np.maximum(boxes[4], world.h_max_m + 5.0)
    boxes[:, :, 0][:, (boxes[0, :, 0] > 80.0)] = np.array([0.0, 0.0, 0.0, 0.0, -1.0])[:, None]  # clear the wall
    origin = np.array([rng.uniform(0.0, 2.5), rng.uniform(0, 30), 10.0])
    target = np.array([119.9, origin[1] + 65.0, 15.0])
    costs = np.full(7, 10.0)
    found = search(origin, boxes, vel, world, costs, 400.0, 1e9, None, target, np.zeros((0, 3)), 60)
    expected = _brute_force(origin, boxes, vel, world, costs, 400.0, target, 60)
    assert expected is not None and found is not None and found[1] == pytest.approx(expected)
    assert found[0][-1] == 2  # the last move: +x, clipped at the wall
    outcome, _ = replay(origin, boxes, vel, world, MOVES * world.stride_m, costs, 400.0, 1e9, None, target,
                        np.zeros((0, 3)), 60, found[0])  # fmt: skip
    assert outcome == SUCCESS


def test_hover_is_a_wait_for_a_box_to_pass():
    # A box taller than the airspace sits on the only way (y = 40-80 between two walls) and slides away along y.
    world = dataclasses.replace(SMALL, size_m=200.0, n_obstacles=3)
    walls = [[95.0, 0.0, 105.0, 40.0, 50.0], [95.0, 80.0, 105.0, 200.0, 50.0], [90.0, 40.0, 110.0, 80.0, 50.0]]
    boxes = np.array(walls).T[:, :, None]
    vel = np.zeros((2, 3, 1))
    vel[0, 2, 0] = 4.0  # away along +x: the gap opens after 2-3 s behind it, the box runs away ahead
    vel[1, 2, 0] = 10.0  # and out of the gap along +y at 10 m/s
    origin, target = np.array([85.0, 60.0, 10.0]), np.array([124.0, 60.0, 10.0])
    costs = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 1.0])  # hovering is cheap: the best wait
    found = search(origin, boxes, vel, world, costs, 1000.0, 1e9, None, target, np.zeros((0, 3)), 50)
    assert found is not None
    actions = found[0]
    assert 6 in actions and actions.count(2) == 3  # it waits, then flies the 3 strides straight across
    outcome, _ = replay(origin, boxes, vel, world, MOVES * world.stride_m, costs, 1000.0, 1e9, None, target,
                        np.zeros((0, 3)), 50, actions)  # fmt: skip
    assert outcome == SUCCESS
    straight = [2] * 4
    blocked, _ = replay(origin, boxes, vel, world, MOVES * world.stride_m, costs, 1000.0, 1e9, None, target,
                        np.zeros((0, 3)), 50, straight)  # fmt: skip
    assert blocked != SUCCESS  # flying at once hits the box


def test_charging_on_the_way_extends_the_range():
    world = dataclasses.replace(SMALL, n_obstacles=1)
    boxes = np.array([0.0, 0.0, 0.0, 0.0, -1.0]).reshape(5, 1, 1)  # padding: no box
    vel = np.zeros((2, 1, 1))
    origin, target, station = np.array([5.0, 5.0, 10.0]), np.array([114.0, 5.0, 10.0]), np.array([[55.0, 5.0, 10.0]])
    costs = np.full(7, 10.0)
    # 10 moves at 10 J (x = 105 is in the target's ball): 70 J do not last without the station halfway.
    assert search(origin, boxes, vel, world, costs, 70.0, 100.0, None, target, np.zeros((0, 3)), 40) is None
    found = search(origin, boxes, vel, world, costs, 70.0, 100.0, None, target, station, 40, exhaustive=False)
    assert found is not None and found[0] == [2] * 10
    # Refilled at x = 55 (x = 45 and 65 are on the ball's surface, left out by the margin), then 5 moves on.
    assert found[1] == pytest.approx(100.0 - 5 * 10.0)
