"""The lazy goal search (uavexp.sim.lazy through GoalDistances) against whole breadth-first fields."""

from __future__ import annotations

import numpy as np
import pytest

from uavexp.sim import BatchSim, lazy, make_config, planner
from uavexp.sim.config import WorldConfig
from uavexp.sim.paths import GoalDistances
from uavexp.sim.planner import Grid


@pytest.fixture(autouse=True)
def _compiled_searches():
    """The lazy search runs once the process compiles its searches; compile them now."""
    lazy.lookup()
    assert planner.compiling()


def _worlds(n_obstacles: int, n: int, seed: int, **world: object):
    cfg = make_config(n_obstacles=n_obstacles, **world)
    sim = BatchSim(cfg, n)
    sim.reset_worlds(range(n), rngs=[np.random.default_rng(seed + i) for i in range(n)])
    return cfg.world, sim


def _whole_fields(world: WorldConfig, sim: BatchSim, i: int) -> tuple[Grid, list[np.ndarray]]:
    grid = Grid(sim.pos[i], sim.boxes[:, :, i : i + 1], world)
    goals = (sim.target[i], sim.cs[i])
    return grid, [grid.distances(grid.goal_nodes(g, world.goal_radius_m)) for g in goals]


def _random_nodes(grid: Grid, rng: np.random.Generator, k: int) -> np.ndarray:
    idx = np.stack([rng.integers(0, n, k) for n in grid.shape], axis=1) + 1
    return np.ravel_multi_index(tuple(idx.T), grid.padded)


@pytest.mark.parametrize(("n_obstacles", "seed"), [(0, 0), (10, 1), (30, 2), (60, 3)])
def test_lazy_distances_are_the_whole_fields_at_every_node_asked_in_any_order(n_obstacles, seed):
    world, sim = _worlds(n_obstacles, 4, 1000 * seed)
    gd = GoalDistances(4, world)
    for i in range(4):
        gd.reset(i, sim.pos[i], sim.boxes[:, :, i : i + 1], sim.target[i], sim.cs[i])
    whole = [_whole_fields(world, sim, i) for i in range(4)]
    rng = np.random.default_rng(seed)
    for _ in range(25):  # many small queries: each resumes a search where an earlier one stopped
        worlds = rng.integers(0, 4, 6)
        to_target = rng.random(6) < 0.5
        nodes = [_random_nodes(whole[w][0], rng, 1)[0] for w in worlds]
        pos = np.array([whole[w][0].points(np.array([v]))[0] for w, v in zip(worlds, nodes)])
        got = gd.moves(pos, to_target, worlds)
        want = [whole[w][1][0 if t else 1][v] for w, t, v in zip(worlds, to_target, nodes)]
        np.testing.assert_array_equal(got, want)


def test_lazy_distances_survive_a_full_pool_a_shrinking_batch_and_a_new_station():
    world, sim = _worlds(10, 3, 77)
    gd = GoalDistances(3, world)
    gd.pool = np.empty(8, dtype=np.int64)  # far too small: every search spills and the pool is regrown
    for i in range(3):
        gd.reset(i, sim.pos[i], sim.boxes[:, :, i : i + 1], sim.target[i], sim.cs[i])
    whole = [_whole_fields(world, sim, i) for i in range(3)]
    rng = np.random.default_rng(5)

    def check(worlds_now: list[int], original: list[int], which: int) -> None:
        nodes = [_random_nodes(whole[o][0], rng, 4) for o in original]
        pos = np.concatenate([whole[o][0].points(v) for o, v in zip(original, nodes)])
        got = gd.moves(pos, np.full(len(pos), which == 0), np.repeat(worlds_now, 4))
        want = np.concatenate([whole[o][1][which][v] for o, v in zip(original, nodes)])
        np.testing.assert_array_equal(got, want)

    check([0, 1, 2], [0, 1, 2], 0)
    assert len(gd.pool) > 8
    gd.keep(np.array([2, 0]))  # world 2 is now 0, world 0 is now 1
    check([0, 1], [2, 0], 0)
    check([0, 1], [2, 0], 1)
    new_cs = sim.target[1:2]  # world 1's target as world 0's (was 2's) new station
    gd.retarget_stations(np.array([0]), new_cs)
    grid = whole[2][0]
    field = grid.distances(grid.goal_nodes(new_cs[0], world.goal_radius_m))
    nodes = _random_nodes(grid, rng, 8)
    np.testing.assert_array_equal(gd.moves(grid.points(nodes), np.zeros(8, bool), np.zeros(8, int)), field[nodes])


@pytest.mark.parametrize("seed", range(3))
def test_the_compiled_path_next_is_the_numpy_one(seed, monkeypatch):
    world, sim = _worlds(10, 5, 500 + seed)
    rng = np.random.default_rng(seed)
    queries = []
    for _ in range(10):
        pos = sim.pos + rng.integers(-3, 4, (5, 3)) * world.stride_m
        ends = pos[:, None, :] + planner.DIRECTIONS[None] * world.stride_m
        queries.append((ends, pos, rng.random(5) < 0.5, np.arange(5), rng.random((5, 6)) < 0.1))

    def answers() -> list[np.ndarray]:
        gd = GoalDistances(5, world)
        for i in range(5):
            gd.reset(i, sim.pos[i], sim.boxes[:, :, i : i + 1], sim.target[i], sim.cs[i])
        return [gd.path_next(*q) for q in queries]

    compiled = answers()
    monkeypatch.setattr(planner, "compiling", lambda: False)  # a short process: whole fields, numpy lookups
    for got, want in zip(compiled, answers()):
        np.testing.assert_array_equal(got, want)


def test_a_batch_of_many_worlds_searches_compiled_from_its_first_field_and_a_few_worlds_do_not(monkeypatch):
    monkeypatch.setattr(planner, "_compiled", {})
    monkeypatch.setattr(planner, "_searches", 0)
    world = WorldConfig(observation="guided")
    GoalDistances(2, world)  # a short job's batch: numpy frontiers until COMPILE_AFTER searches
    assert not planner.compiling()
    GoalDistances(planner.COMPILE_AFTER // 2, world)  # its first reset alone runs COMPILE_AFTER searches
    assert planner.compiling()
