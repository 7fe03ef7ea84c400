"""The observation: its layout and bounds, the values of its blocks, the range sensors, the lookahead."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import as_boxes, assert_sensors_match_reference, make_env

import uavexp.sim.core
from uavexp.agents import ClimbCruisePolicy
from uavexp.sim.config import OBSERVATIONS, WorldConfig, make_config
from uavexp.sim.core import MOVES, BatchSim
from uavexp.sim.observation import LOOKAHEAD, MEMORY, ObservationModel, observation_bounds, observation_layout
from uavexp.sim.rule import HOVER
from uavexp.sim.world import Scenario, parse_scenario, sample_scenario

# The selector tests' world (tests/sim/test_selector.py): start (500, 500, 50), target 400 m east, CS 400 m west.
SEL = {
    "start": [500.0, 500.0, 50.0],
    "target": [900.0, 500.0, 50.0],
    "charging_station": [100.0, 500.0, 50.0],
    "obstacles": [],
}


# ------------------------------------------------------------------- layout


def test_observation_layouts():
    assert observation_layout("default", 16) == [
        ("sensors", 16), ("target_rel", 3), ("cs_rel", 3), ("battery", 1), ("task", 1), ("altitude", 1),
    ]  # fmt: skip
    assert observation_layout("paper", 16) == [("sensors", 16), ("target_rel", 3), ("cs_rel", 3)]


def test_default_observation_values(env):
    obs, _ = env.reset(options={"scenario": {**SEL, "battery": 0.25, "obstacles": []}})
    assert obs.dtype == np.float32 and obs.shape == (25,)
    np.testing.assert_array_equal(obs[:16], np.ones(16, dtype=np.float32))
    np.testing.assert_allclose(obs[16:19], [0.4, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_allclose(obs[19:22], [-0.4, 0.0, 0.0], rtol=1e-6)
    assert obs[22] == pytest.approx(0.25) and obs[23] == 0.0 and obs[24] == pytest.approx(50.0 / 160.0)


def test_paper_observation_values():
    env = make_env(observation="paper")
    obs, _ = env.reset(options={"scenario": {**SEL, "battery": 0.25}})
    assert obs.shape == (22,)
    np.testing.assert_allclose(obs[16:22], [0.4, 0.0, 0.0, -0.4, 0.0, 0.0], rtol=1e-6)


def test_custom_ray_count_and_fov():
    env = make_env(n_rays=8, r_fov_m=50.0)
    obs, _ = env.reset(options={"scenario": {**SEL, "battery": 1.0, "obstacles": [[520.0, 400.0, 40.0, 200.0, 100.0]]}})
    assert obs.shape == (17,)
    np.testing.assert_allclose(obs[0] * 50.0, 20.0, rtol=1e-6)
    np.testing.assert_allclose(obs[1] * 50.0, 20.0 * math.sqrt(2.0), rtol=1e-6)
    assert obs[2] == 1.0 and obs[4] == 1.0


# ------------------------------------------------------------------ sensors


def _sensor_worlds(rng, world, n_worlds):
    scenarios = []
    for _ in range(n_worlds):
        w = WorldConfig(**{**world.__dict__, "n_obstacles": int(rng.integers(0, 16))})
        s = sample_scenario(rng, w)
        scenarios.append(Scenario(s.obstacles, s.start, s.target, s.charging_station, battery=1.0))
    return scenarios


@pytest.mark.parametrize(
    ("world", "n_worlds"),
    [
        (WorldConfig(n_obstacles=15), 200),
        (WorldConfig(size_m=300.0, n_obstacles=15, obstacle_size_min_m=10.0, obstacle_size_max_m=60.0), 150),
    ],
    ids=["paper-world", "dense-world"],
)
def test_sensors_equal_brute_force_ray_marching(world, n_worlds):
    rng = np.random.default_rng(12345)
    scenarios = _sensor_worlds(rng, world, n_worlds)
    sim = BatchSim(make_config(world=world), num_worlds=n_worlds)
    obs = sim.reset_worlds(range(n_worlds), rngs=[np.random.default_rng(i) for i in range(n_worlds)],
                           scenarios=scenarios)  # fmt: skip
    grazing = hits = 0
    for i, s in enumerate(scenarios):
        sensors = obs[i, :16].astype(float) * 100.0
        grazing += assert_sensors_match_reference(sensors, as_boxes(s.obstacles), s.start)
        hits += int((sensors < 100.0).sum())
    assert hits > 50  # many rays saw an obstacle
    assert grazing <= 0.01 * 16 * n_worlds
    # after a step the sensors follow the UAV
    res = sim.step(rng.integers(0, 7, n_worlds))
    for i, s in enumerate(scenarios):
        if res.outcome[i] == 0:
            assert_sensors_match_reference(res.obs[i, :16].astype(float) * 100.0, as_boxes(s.obstacles), sim.pos[i])


# ---------------------------------------------------------------- lookahead


@pytest.mark.parametrize("seed", range(5))
def test_lookahead_says_which_moves_arrive(seed):
    rng = np.random.default_rng(seed)
    cfg = make_config(n_obstacles=0, observation="lookahead", near_field_m=30.0)
    target = rng.uniform([100, 100, 40], [900, 900, 120])
    start = target + rng.uniform(-14.0, 14.0, 3)
    while np.linalg.norm(start - target) <= 10.0:
        start = target + rng.uniform(-14.0, 14.0, 3)
    scenario = parse_scenario(
        {"start": start.tolist(), "target": target.tolist(), "charging_station": [950, 950, 50], "obstacles": [],
         "battery": 1.0}, cfg.world)  # fmt: skip
    sim = BatchSim(cfg, 6)
    obs = sim.reset_worlds(range(6), rngs=[np.random.default_rng(0)] * 6, scenarios=[scenario] * 6)
    gap = obs[0, -12:-6]
    res = sim.step(np.arange(6))  # world k takes move k
    assert np.array_equal(res.outcome == 1, gap <= 0)
    assert sim.observation_bounds()[0].shape == (obs.shape[1],) == (40,)
    assert not obs[0, -6:].any()  # no box: no move is blocked


def test_lookahead_says_which_moves_would_collide():
    cfg = make_config(n_obstacles=1, observation="lookahead")
    scenario = parse_scenario(
        {"start": [100, 100, 30], "target": [900, 900, 50], "charging_station": [950, 50, 50],
         "obstacles": [[105, 50, 40, 100, 35]], "battery": 1.0}, cfg.world)  # fmt: skip
    sim = BatchSim(cfg, 6)
    obs = sim.reset_worlds(range(6), rngs=[np.random.default_rng(0)] * 6, scenarios=[scenario] * 6)
    blocked = obs[0, -6:]
    res = sim.step(np.arange(6))
    assert np.array_equal(res.outcome == 2, blocked == 1)
    assert blocked.tolist() == [0, 0, 1, 0, 0, 0]  # only forward (+x) runs into the box 5 m ahead


# ------------------------------------------------------------------- guided

# A wall 20 m thick and 150 m tall across the map between the start and the target (tests/sim/test_planner.py).
WALL = {"start": [180, 100, 50], "target": [300, 100, 50], "charging_station": [100, 900, 50],
        "obstacles": [[190, 0, 20, 1000, 150]], "battery": 1.0}  # fmt: skip


def _guided(n: int, scenario: dict, **kwargs) -> tuple[BatchSim, np.ndarray]:
    cfg = make_config(n_obstacles=len(scenario.get("obstacles", [])), observation="guided", metric="planner", **kwargs)
    sim = BatchSim(cfg, n)
    obs = sim.reset_worlds(range(n), rngs=[np.random.default_rng(0)] * n,
                           scenarios=[parse_scenario(scenario, cfg.world)] * n)  # fmt: skip
    return sim, obs


def test_guided_is_the_lookahead_plus_the_shortest_paths_block():
    assert observation_layout("guided", 16) == [*observation_layout("lookahead", 16), ("path_next", 6)]
    low, high = observation_bounds(WorldConfig(observation="guided"))
    assert (low[-6:] == -1).all() and (high[-6:] == 1).all()


def test_guided_says_the_way_over_the_wall():
    # In front of the wall the shortest path climbs: 10 strides up to its roof, 11 across, 10 down onto the node
    # 10 m short of the target (31 moves). Up is one move shorter (30), forward runs into the wall, down, back
    # and sideways are one longer (32).
    sim, obs = _guided(1, WALL)
    assert obs[0, -6:].tolist() == [-1, 1, 1, 1, 1, 1]  # up, down, +x, -x, +y, -y
    assert sim._paths is not None and sim._paths(sim.pos, np.array([True]))[0] == 310.0
    # On the wall's roof only +x shortens the path: down runs into the wall.
    for action in [0] * 10 + [2] * 2:
        obs = sim.step(np.array([action])).obs
    np.testing.assert_array_equal(sim.pos[0], [200, 100, 150])
    assert obs[0, -6:].tolist() == [1, 1, -1, 1, 1, 1]
    # Past its far side (x = 210, still its closed footprint), down shortens the path as much as +x does.
    obs = sim.step(np.array([2])).obs
    assert obs[0, -6:].tolist() == [1, 1, -1, 1, 1, 1]
    obs = sim.step(np.array([2])).obs
    assert obs[0, -6:].tolist() == [1, -1, -1, 1, 1, 1]


def test_following_the_guided_block_flies_a_shortest_path():
    cfg = make_config(world="urban10", observation="guided", metric="planner")
    n = 12
    sim = BatchSim(cfg, n)
    scenarios = [sample_scenario(np.random.default_rng(s), cfg.world) for s in range(n)]
    scenarios = [Scenario(s.obstacles, s.start, s.target, s.charging_stations, battery=1.0) for s in scenarios]
    obs = sim.reset_worlds(range(n), rngs=[np.random.default_rng(0)] * n, scenarios=scenarios)
    assert sim._paths is not None
    planned = sim._paths.moves(sim.pos, np.ones(n, dtype=bool))
    outcome, steps = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=int)
    for t in range(1, int(planned.max()) + 2):
        res = sim.step(obs[:, -6:].argmin(axis=1))  # a move that shortens the path: the first −1
        obs = res.obs
        new = (outcome == 0) & (res.outcome != 0)
        outcome[new], steps[new] = res.outcome[new], t
    assert (planned > 0).all()
    assert (outcome == 1).all()  # every world completed, none collided
    np.testing.assert_array_equal(steps, planned)  # in exactly the planned number of moves


def test_the_guided_block_points_at_the_charge_goal():
    # 150 m of range and the target 400 m away: charge first, at the station 60 m west along the same line.
    sim, obs = _guided(1, {**SEL, "charging_station": [440, 500, 50], "battery": 0.05})
    assert not sim.task_target[0]
    assert obs[0, -6:].tolist() == [1, 1, 1, -1, 1, 1]  # -x, toward the station


def test_the_guided_block_survives_shrinking_the_batch():
    cfg = make_config(world="urban10", observation="guided", metric="planner")
    sim = BatchSim(cfg, 6)
    sim.reset_worlds(range(6), rngs=[np.random.default_rng(s) for s in range(6)])
    sim.step(np.zeros(6, dtype=np.int64))
    before = sim.observe()
    sim.keep_worlds([4, 1])
    np.testing.assert_array_equal(sim.observe(), before[[4, 1]])


def _memory(steps: int = 32) -> tuple[BatchSim, np.ndarray]:
    cfg = make_config(n_obstacles=0, observation="memory", memory_steps=steps)
    sim = BatchSim(cfg, 1)
    scenario = parse_scenario({**SEL, "battery": 1.0}, cfg.world)
    return sim, sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[scenario])


def test_memory_is_the_lookahead_plus_the_visits_block_and_reads_no_map():
    assert observation_layout("memory", 16) == [*observation_layout("lookahead", 16), ("visited_next", 6)]
    sim, obs = _memory()
    assert sim._paths is None  # no shortest paths: nothing reads the map
    assert obs[0, -6:].tolist() == [0] * 6  # only the start was flown, and no move ends there


def test_memory_counts_the_visits_where_each_move_ends():
    sim, _ = _memory()
    obs = sim.step(np.array([2])).obs  # +x: the start lies behind (-x)
    assert obs[0, -6:].tolist() == pytest.approx([0, 0, 0, 1 / 3, 0, 0])
    obs = sim.step(np.array([3])).obs  # back home: +x leads where it was once
    assert obs[0, -6:].tolist() == pytest.approx([0, 0, 1 / 3, 0, 0, 0])
    obs = sim.step(np.array([2])).obs  # a loop: home is behind, visited twice
    assert obs[0, -6:].tolist() == pytest.approx([0, 0, 0, 2 / 3, 0, 0])
    for _ in range(4):
        obs = sim.step(np.array([2 + sim.steps[0] % 2])).obs  # on between home and 510
    assert obs[0, -6:].max() == 1.0  # capped at 3 visits


def test_memory_forgets_what_is_older_than_its_span_and_starts_afresh_each_episode():
    sim, _ = _memory(steps=2)
    sim.step(np.array([2]))
    obs = sim.step(np.array([2])).obs  # at x = 520: remembers 510 and 520, no longer the start
    assert obs[0, -6:].tolist() == pytest.approx([0, 0, 0, 1 / 3, 0, 0])
    obs = sim.step(np.array([3])).obs  # at 510: 520 ahead remembered, 500 behind forgotten
    assert obs[0, -6:].tolist() == pytest.approx([0, 0, 1 / 3, 0, 0, 0])
    scenario = parse_scenario({**SEL, "start": [510.0, 500.0, 50.0], "battery": 1.0}, sim.world)
    obs = sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[scenario])
    assert obs[0, -6:].tolist() == [0] * 6  # a new episode remembers only its start


def test_the_memory_block_survives_shrinking_the_batch():
    cfg = make_config(world="urban10", observation="memory")
    sim = BatchSim(cfg, 6)
    sim.reset_worlds(range(6), rngs=[np.random.default_rng(s) for s in range(6)])
    for a in (2, 3, 2):
        before = sim.step(np.full(6, a)).obs
    assert before[:, -6:].any()
    sim.keep_worlds([4, 1])
    np.testing.assert_array_equal(sim.observe(), before[[4, 1]])


def test_hinted_is_the_memory_plus_the_heuristic_s_move_and_reads_no_map():
    assert observation_layout("hinted", 16) == [*observation_layout("memory", 16), ("hint_next", 6)]
    cfg = make_config(world="grid_city", observation="hinted")
    n = 32
    sim = BatchSim(cfg, n)
    obs = sim.reset_worlds(range(n), rngs=[np.random.default_rng(s) for s in range(n)])
    assert sim._paths is None  # no shortest paths: nothing reads the map
    heuristic = ClimbCruisePolicy(cfg)
    rng = np.random.default_rng(0)
    seen = set()
    for step in range(120):
        action = heuristic.predict(obs)[0]
        hint = obs[:, -6:]
        assert set(np.unique(hint)) <= {0.0, 1.0} and (hint.sum(axis=1) <= 1).all()  # one-hot, or none
        np.testing.assert_array_equal(np.where(hint.any(axis=1), hint.argmax(axis=1), HOVER), action)
        seen.update(action.tolist())
        # Half the worlds follow the hint, half fly at random: the hint is the rule's on any state.
        act = np.where(np.arange(n) % 2 == 0, action, rng.integers(0, 7, n))
        result = sim.step(act)
        obs = result.obs
        if (result.terminated | result.truncated).any():
            done = np.flatnonzero(result.terminated | result.truncated)
            obs[done] = sim.reset_worlds(done, rngs=[np.random.default_rng(1000 + step + i) for i in done])
    assert {0, 2, 3, 4, 5} <= seen  # climbs and all four horizontal moves were hinted
    # The memory entries are the memory observation's on the same flight.
    mem = BatchSim(make_config(world="grid_city", observation="memory"), 2)
    obs_m = mem.reset_worlds(range(2), rngs=[np.random.default_rng(s) for s in range(2)])
    hin = BatchSim(cfg, 2)
    obs_h = hin.reset_worlds(range(2), rngs=[np.random.default_rng(s) for s in range(2)])
    for a in (0, 2, 3, 2, 4, 5):
        np.testing.assert_array_equal(obs_h[:, :-6], obs_m)
        obs_m, obs_h = mem.step(np.full(2, a)).obs, hin.step(np.full(2, a)).obs


# -------------------------------------------------------- the model on arrays


def test_core_still_exports_observation_layout():
    assert uavexp.sim.core.observation_layout is observation_layout


@pytest.mark.parametrize("observation", OBSERVATIONS)
def test_bounds_follow_the_layout(observation):
    world = WorldConfig(observation=observation, n_rays=8)
    low, high = observation_bounds(world)
    sim = BatchSim(make_config(world=world), 1)
    assert low.dtype == high.dtype == np.float32
    assert low.shape == high.shape == (sim.obs_dim,) == (sum(n for _, n in observation_layout(observation, 8)),)
    for got, want in zip(sim.observation_bounds(), (low, high)):
        np.testing.assert_array_equal(got, want)
    assert (low < high).all()


@pytest.mark.parametrize("observation", OBSERVATIONS)
def test_the_model_on_the_sim_arrays_gives_the_sims_observation(observation):
    cfg = make_config(n_obstacles=20, observation=observation, near_field_m=30.0)
    n = 16
    sim = BatchSim(cfg, n)
    sim.reset_worlds(range(n), rngs=[np.random.default_rng(i) for i in range(n)])
    sim.step(np.random.default_rng(0).integers(0, 7, n))
    model = ObservationModel(cfg.world, sim.energy.capacity_j, MOVES * cfg.world.stride_m, sim.low, sim.high)
    sensors, touch, ends = model.sense(sim.pos, sim.boxes)
    assert (touch is None) == (ends is None) == (observation not in LOOKAHEAD)
    assert (sim._paths is not None) == (observation == "guided")  # the guided block reads the paths
    trail = sim._trail if observation in MEMORY else None  # the memory block reads the track
    state = (sim.pos, sim.target, sim.cs, sim.battery_j, sim.task_target)
    obs = model.observe(*state, sensors, touch, ends, sim._paths, np.arange(n), trail)
    np.testing.assert_array_equal(obs, sim.observe())


def test_the_model_wants_the_action_table_with_hover_last():
    world = WorldConfig()
    with pytest.raises(ValueError, match="hover last"):
        ObservationModel(world, 1.0, MOVES[:-1] * world.stride_m, np.zeros(3), np.ones(3))
