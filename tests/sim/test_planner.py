"""The lattice planner: free nodes, shortest paths against a graph reference, bounds, the planner selector."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from uavexp.sim import BatchSim, make_config, parse_scenario
from uavexp.sim.config import WorldConfig
from uavexp.sim.geometry import columns, points_in_boxes, segment_hits_boxes, to_boxes
from uavexp.sim.planner import DIRECTIONS, UNREACHED, Grid
from uavexp.sim.selector import moves_lower_bound, plan_task
from uavexp.sim.world import sample_scenario

# A small airspace keeps the reference graph cheap.
WORLD = WorldConfig(size_m=200.0, h_max_m=60.0, n_obstacles=4, obstacle_size_min_m=20.0, obstacle_size_max_m=60.0,
                    obstacle_height_min_m=10.0, obstacle_height_max_m=60.0)  # fmt: skip


def random_boxes(rng: np.random.Generator, n: int, thin: bool) -> np.ndarray:
    rows = []
    for _ in range(n):
        x, y = rng.uniform(0, 180, 2)
        lx = rng.uniform(1, 9) if thin and rng.random() < 0.5 else rng.uniform(20, 60)
        rows.append([x, y, lx, rng.uniform(20, 60), rng.uniform(10, 60)])
    return columns(to_boxes(rows)[None])


def reference_distances(grid: Grid, cols: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Fewest moves by scipy's graph search over every lattice edge whose segment misses every box."""
    nodes = np.ravel_multi_index(tuple(np.indices(grid.shape).reshape(3, -1) + 1), grid.padded)  # every inner node
    pts = grid.points(nodes)
    free = ~points_in_boxes(pts, cols).any(axis=0)
    index = {int(n): k for k, n in enumerate(nodes)}
    rows, cols_ = [], []
    for d in (0, 2, 4):  # the + directions; the graph is undirected
        ends = pts + DIRECTIONS[d] * grid.stride
        nxt = nodes + grid.offsets[d]
        ok = np.array([int(n) in index for n in nxt]) & free
        ok[ok] &= free[[index[int(n)] for n in nxt[ok]]]
        a = np.flatnonzero(ok)
        hit = segment_hits_boxes(pts[a], ends[a], np.repeat(cols, len(a), 2)).any(axis=0)
        a = a[~hit]
        rows.append(a)
        cols_.append(np.array([index[int(n)] for n in nxt[a]], dtype=int))
    r, c = np.concatenate(rows), np.concatenate(cols_)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(len(nodes), len(nodes))).tocsr()
    src = [index[int(s)] for s in sources]
    dist = (
        dijkstra(graph, directed=False, indices=src, unweighted=True, min_only=True)
        if src
        else np.full(len(nodes), np.inf)
    )
    out = np.full(len(grid.free), UNREACHED)
    finite = np.isfinite(dist)
    out[nodes[finite]] = dist[finite].astype(int)
    return out


@pytest.mark.parametrize("seed", range(12))
def test_free_nodes_match_the_simulators_point_test(seed):
    rng = np.random.default_rng(seed)
    cols = random_boxes(rng, 4, thin=seed % 2 == 1)
    grid = Grid(np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)]), cols, WORLD)
    inner = np.ravel_multi_index(tuple(np.indices(grid.shape).reshape(3, -1) + 1), grid.padded)
    expected = ~points_in_boxes(grid.points(inner), cols).any(axis=0)
    assert np.array_equal(grid.free[inner], expected)
    assert not grid.free.reshape(grid.padded)[0].any()  # the padding is blocked


@pytest.mark.parametrize("seed", range(12))
def test_shortest_paths_match_a_graph_reference(seed):
    rng = np.random.default_rng(100 + seed)
    cols = random_boxes(rng, 4, thin=seed % 2 == 1)
    origin = np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)])
    grid = Grid(origin, cols, WORLD)
    goal = grid.goal_nodes(np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)]), 10.0)
    ours = grid.distances(goal)
    assert np.array_equal(ours, reference_distances(grid, cols, goal))
    start = grid.node_of(origin)
    assert grid.search([goal]) == [ours[start]]
    if ours[start] > 0:
        moves, end = grid.descend(start, ours)
        assert len(moves) == ours[start] and end in set(goal.tolist())
        assert grid.search([goal], limit=int(ours[start]) - 1) == [UNREACHED]


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_search_gives_the_numpy_frontiers_distances(seed):
    from uavexp.sim.planner import _NO_TABLE, _bfs

    rng = np.random.default_rng(200 + seed)
    cols = random_boxes(rng, 4, thin=seed % 2 == 1)
    grid = Grid(np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)]), cols, WORLD)
    goal = grid.goal_nodes(np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)]), 10.0)
    n = len(grid.free)
    buffers = (np.empty(n, np.int32), np.empty(n, np.int32))
    args = (grid.offsets.astype(np.int64), grid.free, goal.astype(np.int64), *buffers)
    compiled = _bfs()(grid.allowed, *args, True).copy()  # the moves of the table
    np.testing.assert_array_equal(compiled, grid.frontier_distances(goal))
    np.testing.assert_array_equal(grid.distances(goal), compiled)  # whichever distances() runs
    assert (grid.thin is None) == (seed % 2 == 0)
    if grid.thin is None:  # every free pair is a move: the search that reads only the free nodes agrees
        np.testing.assert_array_equal(_bfs()(_NO_TABLE, *args, False), compiled)


def test_lower_bound_never_exceeds_the_shortest_path():
    rng = np.random.default_rng(7)
    for _ in range(20):
        cols = random_boxes(rng, 4, thin=False)
        origin = np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)])
        centre = np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)])
        grid = Grid(origin, cols, WORLD)
        (n,) = grid.search([grid.goal_nodes(centre, 10.0)])
        if n != UNREACHED:
            assert moves_lower_bound(origin, centre, 10.0, 10.0) <= n


@pytest.mark.parametrize("seed", range(12))
def test_allowed_moves_are_free_pairs_of_neighbours_minus_the_thin_box_crossings(seed):
    rng = np.random.default_rng(300 + seed)
    cols = random_boxes(rng, 4, thin=seed % 2 == 1)
    grid = Grid(np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)]), cols, WORLD)
    for d, o in enumerate(grid.offsets):
        pairs = grid.free & np.roll(grid.free, -int(o))
        assert not (grid.allowed[d] & ~pairs).any()
        if seed % 2 == 0:  # no thin box: every free pair
            assert np.array_equal(grid.allowed[d], pairs)


@pytest.mark.parametrize("seed", range(24))
def test_a_straight_path_that_fits_means_the_search_finds_one_within_the_limit(seed):
    rng = np.random.default_rng(200 + seed)
    cols = random_boxes(rng, 4, thin=seed % 2 == 1)
    origin = np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)])
    grid = Grid(origin, cols, WORLD)
    goal = grid.goal_nodes(np.array([rng.uniform(0, 200), rng.uniform(0, 200), rng.uniform(0, 60)]), 10.0)
    (n,) = grid.search([goal])
    for limit in (None, *range(0, 60, 3)):
        if grid.straight_path_fits(goal, limit):
            assert n != UNREACHED and (limit is None or n <= limit)
    if n != UNREACHED and not any(cols[4, :, 0] > 0):
        assert grid.straight_path_fits(goal, n)  # open sky: the monotone path is a shortest one


@pytest.mark.parametrize(("n_obstacles", "goal_radius_m"), [(0, 10.0), (4, 10.0), (8, 10.0), (8, 60.0)])
def test_the_planners_shortcut_decides_as_the_search_alone(n_obstacles, goal_radius_m):
    # A radius of 60 m makes goal sets of hundreds of nodes, of which the shortcut tries the nearest.
    world = WorldConfig(**{**WORLD.__dict__, "n_obstacles": n_obstacles, "goal_radius_m": goal_radius_m})
    rng = np.random.default_rng(n_obstacles)
    for k in range(40 if goal_radius_m < 100 else 10):
        sc = sample_scenario(np.random.default_rng(k), world)
        cols = columns(sc.boxes[None])
        for moves in rng.uniform(5, 60, 4):
            args = (sc.start, sc.target, sc.charging_station, cols, world, float(moves), 0.1)
            assert plan_task(*args) == plan_task(*args, shortcut=False)


WALL = {"start": [100, 100, 50], "target": [300, 100, 50], "charging_station": [100, 200, 50],
        "obstacles": [[190, 0, 20, 1000, 150]]}  # fmt: skip


def battery_for_moves(sim: BatchSim, moves: float) -> float:
    return moves * sim.energy.move_energy_j / sim.energy.capacity_j


@pytest.mark.parametrize(
    ("moves", "expected"), [(80, True), (39 * 1.1 + 0.5, True), (39 * 1.1 - 1.5, False), (30, False)]
)
def test_planner_charges_first_unless_the_path_fits_with_its_margin(moves, expected):
    # Over the wall is 39 moves (the oracle's doctest); the charging station is 9 moves away.
    cfg = make_config(n_obstacles=1, selector={"metric": "planner", "margin": 0.1})
    sim = BatchSim(cfg, 1)
    battery = battery_for_moves(sim, moves)
    sim.reset_worlds(
        [0], rngs=[np.random.default_rng(0)], scenarios=[parse_scenario({**WALL, "battery": battery}, cfg.world)]
    )
    assert bool(sim.task_target[0]) is expected
    pos, target, cs = (np.asarray(WALL[k], float) for k in ("start", "target", "charging_station"))
    assert plan_task(pos, target, cs, sim.boxes[:, :, :1], cfg.world, moves, 0.1) is expected


def test_planner_goes_for_the_target_when_the_station_is_out_of_reach_too():
    cfg = make_config(n_obstacles=1, selector={"metric": "planner", "margin": 0.5})
    far = {**WALL, "charging_station": [900, 900, 50]}
    pos, target, cs = (np.asarray(far[k], float) for k in ("start", "target", "charging_station"))
    cols = columns(to_boxes(far["obstacles"])[None])
    assert plan_task(pos, target, cs, cols, cfg.world, 45.0, 0.5) is True  # fits without the margin only


def test_planner_switches_to_the_station_when_the_target_is_out_of_reach_and_back_after_charging():
    cfg = make_config(n_obstacles=1, selector={"metric": "planner", "margin": 0.0})
    sim = BatchSim(cfg, 1)
    scenario = parse_scenario({**WALL, "battery": battery_for_moves(sim, 45)}, cfg.world)
    sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[scenario])
    assert sim.task_target[0]
    hover = sim.energy.hover_energy_j / sim.energy.move_energy_j
    steps = 0
    while sim.task_target[0]:  # hovering drains the battery until not even the L1 bound fits
        sim.step(np.array([6]))
        steps += 1
    lb = moves_lower_bound(sim.pos[0], sim.target[0], 10.0, 10.0)
    assert sim.battery_j[0] <= (lb - 1) * sim.energy.move_energy_j
    assert steps >= (45 - 20) / hover - 1  # not before the bound says so (20 strides of L1 minus the ball)
    for _ in range(9):  # +y to the charging station at [100, 200, 50]
        res = sim.step(np.array([4]))
    assert res.outcome[0] == 0 and sim.charges[0] == 1 and sim.task_target[0]


def test_goal_distances_are_the_lattice_distances_along_a_flight():
    cfg = make_config(n_obstacles=5, reward={"terms": {"progress": 0.1}, "goal_distance": "geodesic"})
    sim = BatchSim(cfg, 3)
    sim.reset_worlds(range(3), rngs=[np.random.default_rng(s) for s in range(3)])
    grids = [Grid(sim.pos[i], sim.boxes[:, :, i : i + 1], cfg.world) for i in range(3)]
    fields = [
        [g.distances(g.goal_nodes(goal, 10.0)) for goal in (sim.target[i], sim.cs[i])] for i, g in enumerate(grids)
    ]
    rng = np.random.default_rng(0)
    for _ in range(30):
        res = sim.step(rng.integers(0, 6, 3))
        if res.outcome.any():
            break
        for i, g in enumerate(grids):
            for which, to_target in ((0, True), (1, False)):
                expected = fields[i][which][g.node_of(sim.pos[i])] * 10.0
                got = sim._geodesic(sim.pos[i : i + 1], np.array([to_target]), np.array([i]))[0]
                if expected >= 0:
                    assert got == expected


def test_geodesic_progress_pays_for_the_way_over_the_wall_not_for_the_straight_line():
    scenario = {**WALL, "charging_station": [100, 900, 50], "battery": 1.0}
    rewards = {}
    for distance in ("euclidean", "geodesic"):
        cfg = make_config(n_obstacles=1, reward={"terms": {"progress": 0.1}, "goal_distance": distance})
        sim = BatchSim(cfg, 1)
        sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[parse_scenario(scenario, cfg.world)])
        rewards[distance] = [float(sim.step(np.array([a])).reward[0]) for a in [0] * 10 + [2] * 19 + [1] * 10]
    # Every move of the 39-move path over the wall is one stride of progress; the straight line pays
    # nothing net for the climb and the descent, and the climb looks like a loss.
    assert rewards["geodesic"] == pytest.approx([1.0] * 39)
    assert rewards["euclidean"][0] < 0
    assert sum(rewards["euclidean"]) == pytest.approx(sum(rewards["geodesic"]) - 0.1 * (390 - 200), abs=1.0)


def test_a_goal_beyond_the_lattice_s_last_layer_is_entered_by_the_move_the_simulator_clips_at_the_wall():
    # The lattice through y = 100.5 ends at y = 990.5; the target (5 m off the lattice in x, 9.4 m from its last
    # layer in y) has no node within its 10 m ball, and a +y move from (100 or 110, 990.5, 50), clipped at the
    # wall y = 1000, ends 5 m from it.
    world = WorldConfig(n_obstacles=0)
    grid = Grid(np.array([100.0, 100.5, 50.0]), columns(to_boxes(np.zeros((0, 5)))[None]), world)
    target = np.array([105.0, 999.9, 50.0])
    assert len(grid.goal_nodes(target, world.goal_radius_m)) == 0
    entries = grid.wall_entries(target, world.goal_radius_m)
    assert [d for d, _ in entries] == [4]  # +y
    starts = grid.points(entries[0][1])
    assert sorted(starts[:, 0].tolist()) == [100.0, 110.0]
    assert (starts[:, 1] == 990.5).all() and (starts[:, 2] == 50.0).all()
    for node in entries[0][1]:
        end = grid.clipped_end(int(node), 4)
        assert end[1] == 1000.0 and np.linalg.norm(end - target) <= world.goal_radius_m


def test_a_wall_entry_whose_clipped_move_touches_a_box_is_left_out():
    world = WorldConfig(n_obstacles=1)
    target = np.array([105.0, 999.9, 50.0])
    # A box between y = 995 and the wall, over x in [95, 108]: it holds the clipped move from x = 100, not 110.
    grid = Grid(np.array([100.0, 100.5, 50.0]), columns(to_boxes([[95, 995, 13, 5, 100]])[None]), world)
    ((d, nodes),) = grid.wall_entries(target, world.goal_radius_m)
    assert d == 4 and grid.points(nodes)[:, 0].tolist() == [110.0]
