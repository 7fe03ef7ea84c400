"""The simulation core: one step in order, collisions, the airspace, charging, the step limit, batches.

The observation's tests are in test_observation.py, the task selector's in test_selector.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import (
    BACKWARD,
    DOWN,
    FORWARD,
    HOVER,
    LEFT,
    P_HOVER_W,
    P_MOVE_W,
    PAPER_CAPACITY_J,
    RIGHT,
    UP,
    make_env,
    reset_to,
)

from uavexp.sim.config import make_config
from uavexp.sim.core import ACTION_NAMES, MOVES, N_ACTIONS, OUTCOMES, BatchSim
from uavexp.sim.world import parse_scenario

WALL = [100.0, 0.0, 4.0, 1000.0, 50.0]  # x in [100, 104], full width, 50 m tall


def test_action_table_is_the_contract():
    assert N_ACTIONS == 7
    assert ACTION_NAMES == ("up", "down", "forward", "backward", "left", "right", "hover")
    np.testing.assert_array_equal(
        MOVES, [[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 0]]
    )
    assert OUTCOMES == (None, "success", "collision", "low_battery", "stuck")


@pytest.mark.parametrize(
    ("action", "delta"),
    [(UP, (0, 0, 10)), (DOWN, (0, 0, -10)), (FORWARD, (10, 0, 0)), (BACKWARD, (-10, 0, 0)),
     (LEFT, (0, 10, 0)), (RIGHT, (0, -10, 0)), (HOVER, (0, 0, 0))],
)  # fmt: skip
def test_each_action_moves_one_stride(env, action, delta):
    reset_to(env)
    _, _, term, trunc, info = env.step(action)
    assert not term and not trunc and info["outcome"] is None
    np.testing.assert_allclose(info["position"], np.add([500.0, 500.0, 80.0], delta))
    assert info["distance_m"] == (0.0 if action == HOVER else 10.0)


# ---------------------------------------------------------------- collisions


def test_move_through_a_thin_wall_is_a_collision(env):
    reset_to(env, start=[95.0, 500.0, 20.0], obstacles=[WALL])
    _, _, term, trunc, info = env.step(FORWARD)  # 95 -> 105: both ends outside the 4 m wall
    assert term and not trunc
    assert info["outcome"] == "collision"


def test_move_ending_on_a_face_is_a_collision(env):
    reset_to(env, start=[90.0, 500.0, 20.0], obstacles=[WALL])
    _, _, term, _, info = env.step(FORWARD)  # ends at x = 100, on the closed face
    assert term and info["outcome"] == "collision"


def test_move_over_a_lower_obstacle_is_not_a_collision(env):
    reset_to(env, start=[95.0, 500.0, 60.0], obstacles=[WALL])
    _, _, term, _, info = env.step(FORWARD)
    assert not term and info["outcome"] is None
    assert info["position"] == [105.0, 500.0, 60.0]


def test_move_at_exactly_roof_height_flies_over(env):
    reset_to(env, start=[95.0, 500.0, 50.0], obstacles=[WALL])
    _, _, term, _, info = env.step(FORWARD)
    assert not term and info["position"] == [105.0, 500.0, 50.0]
    _, _, term, _, info = env.step(BACKWARD)
    assert not term and info["position"] == [95.0, 500.0, 50.0]


def test_landing_on_the_roof_is_not_a_collision_but_going_lower_is(env):
    reset_to(env, start=[102.0, 500.0, 60.0], obstacles=[WALL])
    _, _, term, _, info = env.step(DOWN)  # ends exactly at the roof, z = 50
    assert not term and info["position"] == [102.0, 500.0, 50.0]
    _, _, term, _, info = env.step(HOVER)  # sitting on the roof
    assert not term
    _, _, term, _, info = env.step(LEFT)  # moving along the roof
    assert not term and info["position"] == [102.0, 510.0, 50.0]
    _, _, term, _, info = env.step(DOWN)
    assert term and info["outcome"] == "collision"


def test_wall_blocks_sideways_moves_below_the_roof(env):
    # a box north of the UAV: the left (+y) move crosses its 4 m thick southern part
    reset_to(env, start=[300.0, 95.0, 20.0], obstacles=[[250.0, 100.0, 100.0, 4.0, 30.0]])
    _, _, term, _, info = env.step(LEFT)
    assert term and info["outcome"] == "collision"


def test_collision_overrides_success(env):
    # target right behind a thin wall, within one stride: the crash comes first
    reset_to(env, start=[95.0, 500.0, 20.0], target=[106.0, 500.0, 20.0], obstacles=[WALL])
    _, _, term, _, info = env.step(FORWARD)
    assert term and info["outcome"] == "collision"


def test_explicit_scenario_with_more_obstacles_than_the_config(env):
    env = make_env(n_obstacles=0)
    obstacles = [[300.0 + 30 * k, 0.0, 4.0, 1000.0, 50.0] for k in range(8)] + [WALL]
    reset_to(env, start=[95.0, 500.0, 20.0], obstacles=obstacles)
    _, _, term, _, info = env.step(FORWARD)
    assert term and info["outcome"] == "collision"
    # and back to a random world with no obstacles
    env.reset(seed=1)
    assert len(env.sim.scenario(0).obstacles) == 0


# ------------------------------------------------------------------ airspace


@pytest.mark.parametrize(
    ("start", "action", "end", "moved"),
    [
        ([995.0, 500.0, 80.0], FORWARD, [1000.0, 500.0, 80.0], 5.0),
        ([1000.0, 500.0, 80.0], FORWARD, [1000.0, 500.0, 80.0], 0.0),
        ([3.0, 500.0, 80.0], BACKWARD, [0.0, 500.0, 80.0], 3.0),
        ([500.0, 996.0, 80.0], LEFT, [500.0, 1000.0, 80.0], 4.0),
        ([500.0, 0.0, 80.0], RIGHT, [500.0, 0.0, 80.0], 0.0),
        ([500.0, 500.0, 155.0], UP, [500.0, 500.0, 160.0], 5.0),
        ([500.0, 500.0, 160.0], UP, [500.0, 500.0, 160.0], 0.0),
        ([500.0, 500.0, 0.0], DOWN, [500.0, 500.0, 0.0], 0.0),
    ],
)
def test_airspace_clipping_still_drains_move_energy(env, start, action, end, moved):
    _, info0 = reset_to(env, start=start)
    _, _, term, trunc, info = env.step(action)
    assert not term and not trunc and info["outcome"] is None
    assert info["position"] == end
    assert info["distance_m"] == pytest.approx(moved)
    assert info["energy_used_j"] == pytest.approx(P_MOVE_W, rel=1e-9)
    assert info0["battery"] - info["battery"] == pytest.approx(P_MOVE_W / PAPER_CAPACITY_J, rel=1e-9)


def test_clipping_respects_a_custom_airspace():
    env = make_env(size_m=200.0, h_min_m=20.0, h_max_m=60.0, obstacle_size_max_m=100.0, n_obstacles=0)
    env.reset(
        options={
            "scenario": {
                "start": [195.0, 100.0, 25.0],
                "target": [10.0, 10.0, 50.0],
                "charging_station": [100.0, 10.0, 50.0],
                "obstacles": [],
                "battery": 1.0,
            }
        }
    )
    assert env.step(FORWARD)[4]["position"] == [200.0, 100.0, 25.0]
    assert env.step(DOWN)[4]["position"] == [200.0, 100.0, 20.0]
    for _ in range(5):
        info = env.step(UP)[4]
    assert info["position"] == [200.0, 100.0, 60.0]


# ------------------------------------------------------- success, battery, charging


def test_success_within_goal_radius(env):
    reset_to(env, start=[880.0, 900.0, 80.0], battery=1.0)
    _, _, term, _, info = env.step(FORWARD)  # exactly 10 m from the target
    assert term and info["outcome"] == "success"


def test_no_success_just_outside_goal_radius(env):
    reset_to(env, start=[879.0, 900.0, 80.0], battery=1.0)
    _, _, term, _, info = env.step(FORWARD)  # 11 m
    assert not term
    _, _, term, _, info = env.step(FORWARD)  # 1 m
    assert term and info["outcome"] == "success"


def test_success_with_an_empty_battery(env):
    _, info = reset_to(env, start=[885.0, 900.0, 80.0], battery=0.001)
    _, _, term, _, info = env.step(FORWARD)
    assert info["battery"] == 0.0
    assert term and info["outcome"] == "success"


def test_success_whatever_the_task_flag(env):
    _, info = reset_to(env, start=[885.0, 900.0, 80.0], battery=0.0)
    assert info["task"] == "charge"
    _, _, term, _, info = env.step(FORWARD)
    assert term and info["outcome"] == "success"


def test_low_battery_away_from_the_cs(env):
    reset_to(env, battery=0.0)
    _, _, term, trunc, info = env.step(HOVER)
    assert term and not trunc and info["outcome"] == "low_battery" and info["battery"] == 0.0


def test_empty_battery_at_the_cs_is_charged_not_a_failure(env):
    _, info = reset_to(env, start=[85.0, 100.0, 80.0], battery=50.0 / PAPER_CAPACITY_J)
    assert info["charges"] == 0
    _, _, term, _, info = env.step(FORWARD)  # arrives 5 m from the CS with an empty battery
    assert not term and info["outcome"] is None
    assert info["battery"] == 1.0 and info["charges"] == 1


def test_charging_restores_full_battery_every_step_in_range(env):
    _, info = reset_to(env, start=[80.0, 100.0, 80.0], battery=0.3)
    _, _, _, _, info = env.step(FORWARD)  # exactly 10 m: in range
    assert info["battery"] == 1.0 and info["charges"] == 1
    _, _, _, _, info = env.step(HOVER)
    assert info["battery"] == 1.0 and info["charges"] == 1  # still there: not a new arrival
    _, _, _, _, info = env.step(FORWARD)  # at the CS
    assert info["battery"] == 1.0 and info["charges"] == 1
    _, _, _, _, info = env.step(FORWARD)  # 10 m past: still in range
    assert info["battery"] == 1.0 and info["charges"] == 1
    _, _, _, _, info = env.step(FORWARD)  # 20 m: out of range, draining again
    assert info["battery"] == pytest.approx(1.0 - P_MOVE_W / PAPER_CAPACITY_J)
    assert info["charges"] == 1
    _, _, _, _, info = env.step(BACKWARD)  # back in: a second arrival
    assert info["battery"] == 1.0 and info["charges"] == 2
    assert info["energy_used_j"] == pytest.approx(5 * P_MOVE_W + P_HOVER_W)


def test_starting_at_the_cs_is_not_an_arrival(env):
    _, info = reset_to(env, start=[105.0, 100.0, 80.0], battery=0.3)
    assert info["charges"] == 0 and info["battery"] == pytest.approx(0.3)
    _, _, _, _, info = env.step(HOVER)
    assert info["battery"] == 1.0 and info["charges"] == 0


def test_gradual_charging_option():
    env = make_env(charge_power_w=1000.0)
    _, info = reset_to(env, start=[90.0, 100.0, 80.0], battery=0.5)
    _, _, _, _, info = env.step(FORWARD)
    expected = 0.5 - P_MOVE_W / PAPER_CAPACITY_J + 1000.0 / PAPER_CAPACITY_J
    assert info["battery"] == pytest.approx(expected, rel=1e-9)
    for _ in range(200):
        _, _, _, _, info = env.step(HOVER)
    assert info["battery"] == 1.0


# ---------------------------------------------------------------- step limit


def test_step_limit_truncates_as_stuck():
    env = make_env(max_steps=5)
    reset_to(env, battery=1.0)
    for _ in range(4):
        _, _, term, trunc, info = env.step(HOVER)
        assert not term and not trunc and info["outcome"] is None
    _, _, term, trunc, info = env.step(HOVER)
    assert trunc and not term and info["outcome"] == "stuck"


def test_terminal_event_on_the_last_step_is_not_stuck():
    env = make_env(max_steps=1)
    reset_to(env, start=[95.0, 500.0, 20.0], obstacles=[WALL])
    _, _, term, trunc, info = env.step(FORWARD)
    assert term and not trunc and info["outcome"] == "collision"


def test_default_step_limit():
    sim = BatchSim(make_config(), 1)
    assert sim.max_steps == math.ceil(3 * math.sqrt(2 * 1000**2 + 160**2) / 10)


# ------------------------------------------------------------ batch semantics


def test_batch_worlds_evolve_like_single_worlds():
    cfg = make_config(n_obstacles=10, max_steps=60, battery_preset="literal")
    n = 6
    batch = BatchSim(cfg, n)
    singles = [BatchSim(cfg, 1) for _ in range(n)]
    ob = batch.reset_worlds(range(n), rngs=[np.random.default_rng(i) for i in range(n)])
    for i, s in enumerate(singles):
        np.testing.assert_array_equal(s.reset_worlds([0], rngs=[np.random.default_rng(i)])[0], ob[i])
    rng = np.random.default_rng(0)
    alive = np.ones(n, dtype=bool)
    for _ in range(60):
        a = rng.integers(0, 7, n)
        res = batch.step(a)
        for i, s in enumerate(singles):
            if not alive[i]:
                continue
            r = s.step(a[i : i + 1])
            np.testing.assert_array_equal(r.obs[0], res.obs[i])
            assert r.reward[0] == res.reward[i]
            assert r.outcome[0] == res.outcome[i]
            assert s.info(0) == batch.info(i)
        alive &= res.outcome == 0
        if not alive.any():
            break
    assert not alive.all()


@pytest.mark.parametrize("selector", ["planner", "euclidean"])
@pytest.mark.parametrize("n_obstacles", [0, 10, 40])
def test_collisions_from_the_lookahead_bits_equal_the_segment_test(selector, n_obstacles):
    # The step takes its collision from the lookahead observation's touch bits; a twin sim is made to run the
    # segment test every step (its bits marked stale). Both must give the same numbers, resets included.
    cfg = make_config(n_obstacles=n_obstacles, observation="lookahead", selector={"metric": selector}, max_steps=80)
    n = 24
    sims = [BatchSim(cfg, n) for _ in range(2)]
    for sim in sims:
        sim.reset_worlds(range(n), rngs=[np.random.default_rng(i) for i in range(n)])
    rng = np.random.default_rng(n_obstacles)
    hits = 0
    for _ in range(400):
        a = rng.choice(7, size=n, p=[0.1, 0.25, 0.2, 0.1, 0.15, 0.1, 0.1])
        sims[1]._touch_boxes = None
        fast, ref = (sim.step(a) for sim in sims)
        for k in ("obs", "reward", "terminated", "truncated", "outcome"):
            np.testing.assert_array_equal(getattr(fast, k), getattr(ref, k))
        hits += int((fast.outcome == 2).sum())
        done = np.flatnonzero(fast.terminated | fast.truncated)
        if done.size:
            np.testing.assert_array_equal(*(sim.reset_worlds(done) for sim in sims))
    assert n_obstacles == 0 or hits > 10


def test_a_position_written_from_outside_is_tested_for_collision_not_taken_from_stale_bits():
    cfg = make_config(n_obstacles=1, observation="lookahead", selector={"metric": "planner"})
    sim = BatchSim(cfg, 1)
    scenario = {"start": [50, 500, 20], "target": [900, 500, 20], "charging_station": [50, 900, 20],
                "obstacles": [WALL], "battery": 1.0}  # fmt: skip
    sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[parse_scenario(scenario, cfg.world)])
    assert not sim.step(np.array([FORWARD])).terminated[0]  # 60 m from the wall: no touch
    sim.pos[0] = [95.0, 500.0, 20.0]  # 5 m before it
    assert OUTCOMES[sim.step(np.array([FORWARD])).outcome[0]] == "collision"


@pytest.mark.parametrize("observation", ["default", "lookahead"])
def test_kept_worlds_go_on_as_in_the_whole_batch(observation):
    cfg = make_config(n_obstacles=10, observation=observation, selector={"metric": "planner"}, max_steps=60)
    n, kept = 10, [7, 2, 5]
    whole, part = BatchSim(cfg, n), BatchSim(cfg, n)
    for sim in (whole, part):
        sim.reset_worlds(range(n), rngs=[np.random.default_rng(i) for i in range(n)])
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.integers(0, 7, n)
        whole.step(a)
        part.step(a)
    part.keep_worlds(kept)
    assert part.num_worlds == 3 and part.boxes.shape[2] == 3
    for _ in range(120):
        a = rng.integers(0, 7, n)
        w, p = whole.step(a), part.step(a[kept])
        for k in ("obs", "reward", "terminated", "truncated", "outcome"):
            np.testing.assert_array_equal(getattr(w, k)[kept], getattr(p, k))
        assert [whole.info(i) for i in kept] == [part.info(j) for j in range(3)]
        done = np.flatnonzero(w.terminated | w.truncated)
        if done.size:  # each world draws its next episode from its own generator
            whole.reset_worlds(done)
            mine = [j for j, i in enumerate(kept) if i in set(done)]
            if mine:
                part.reset_worlds(mine)
    with pytest.raises(ValueError, match="at least one"):
        part.keep_worlds([])


def test_step_rejects_bad_actions():
    sim = BatchSim(make_config(), 2)
    sim.reset_worlds(range(2), rngs=[np.random.default_rng(0), np.random.default_rng(1)])
    for bad in ([0], [0, 7], [-1, 0], [0.5, 1.0], "ab", [1, 2, 3]):
        with pytest.raises(ValueError, match="action"):
            sim.step(np.array(bad))
    sim.step(np.array([6, 6], dtype=np.int8))  # any integer dtype


def test_env_step_rejects_bad_actions(env):
    env.reset(seed=0)
    for bad in (7, -1, 2.5):
        with pytest.raises(ValueError):
            env.step(bad)


def test_scenario_round_trip(env):
    env.reset(seed=3)
    s = env.sim.scenario(0)
    info = env.sim.info(0)
    assert s.obstacles.shape == (5, 5)
    assert s.battery == pytest.approx(info["battery"])
    obs2, _ = make_env().reset(
        options={
            "scenario": {
                "start": s.start.tolist(),
                "target": s.target.tolist(),
                "charging_station": s.charging_station.tolist(),
                "obstacles": s.obstacles.tolist(),
                "battery": s.battery,
            }
        }
    )
    np.testing.assert_allclose(obs2, env.sim.observe()[0], atol=1e-6)


def test_random_initial_battery_is_between_b_min_and_full():
    env = make_env()
    for seed in range(30):
        _, info = env.reset(seed=seed)
        s = env.sim.scenario(0)
        d_cs = float(np.linalg.norm(s.start - s.charging_station))
        b_min = min(d_cs / 3000.0, 1.0)
        assert b_min - 1e-12 <= info["battery"] <= 1.0
