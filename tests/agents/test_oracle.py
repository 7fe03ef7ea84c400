"""The oracle planner on hand-built scenarios with known shortest paths, and on random worlds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uavexp  # noqa: F401
from uavexp.agents.oracle import OraclePolicy, plan_episode
from uavexp.experiment.evaluate import run_episodes
from uavexp.report.tables import format_table, spl, summarize
from uavexp.sim import make_config


def fly(scenario: dict) -> tuple[object, dict, int]:
    """Plan the scenario, fly the plan in the env; returns (plan, last info, steps)."""
    env = gym.make("uavexp/UAVNav-v0")
    env.reset(seed=0, options={"scenario": scenario})
    plan = plan_episode(env.unwrapped.sim, 0)
    info: dict = {}
    steps = 0
    for action in plan.actions:
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    return plan, info, steps


BASE = {"start": [100, 100, 50], "target": [300, 100, 50], "charging_station": [900, 900, 50], "battery": 1.0}


def test_flies_over_a_wall_lower_than_the_ceiling():
    # A 150 m wall across the whole world: 10 strides up to its roof, 20 across, 9 down to the goal sphere.
    plan, info, steps = fly({**BASE, "obstacles": [[190, 0, 20, 1000, 150]]})
    assert plan.feasible and not plan.charge_first
    assert info["outcome"] == "success" and steps == 39
    assert info["distance_m"] == pytest.approx(390.0)


def test_detours_around_a_wall_taller_than_the_ceiling():
    # 200 m tall (no fly-over), covering y in [0, 500]: round it at y = 510 (y = 500 touches its face).
    plan, info, steps = fly({**BASE, "obstacles": [[190, 0, 20, 500, 200]]})
    assert plan.feasible and info["outcome"] == "success"
    assert steps == 41 + 20 + 40 and info["distance_m"] == pytest.approx(1010.0)


def test_stops_to_charge_when_the_battery_cannot_reach_the_target():
    # 80 strides to the target, but 10% of 37.8 kJ lasts 30: charge 19 strides away, then 98 more.
    scenario = {
        "start": [100, 100, 50],
        "target": [900, 100, 50],
        "charging_station": [100, 300, 50],
        "obstacles": [],
        "battery": 0.1,
    }
    plan, info, steps = fly(scenario)
    assert plan.feasible and plan.charge_first
    assert info["outcome"] == "success" and info["charges"] == 1
    assert steps == 19 + 98 and info["distance_m"] == pytest.approx(1170.0)


def test_an_unreachable_charging_station_is_infeasible():
    scenario = {
        "start": [100, 100, 50],
        "target": [900, 100, 50],
        "charging_station": [100, 900, 50],
        "obstacles": [],
        "battery": 0.1,
    }
    env = gym.make("uavexp/UAVNav-v0")
    env.reset(seed=0, options={"scenario": scenario})
    assert not plan_episode(env.unwrapped.sim, 0).feasible


@pytest.mark.parametrize("n_obstacles", [0, 10])
def test_feasible_plans_always_succeed_on_random_worlds(n_obstacles):
    cfg = make_config(n_obstacles=n_obstacles)
    policy = OraclePolicy()
    df = run_episodes(policy, cfg, n_obstacles, range(2_000_000, 2_000_024), batch_size=24)
    feasible = {2_000_000 + i: plan.feasible for i, plan in policy.info.items()}
    df["feasible"] = df["episode_seed"].map(feasible)
    assert (df.loc[df["feasible"], "outcome"] == "success").all()
    assert (df.loc[~df["feasible"], "outcome"] != "success").all()
    assert df["feasible"].mean() > 0.8
    done = df[df["outcome"] == "success"]
    assert np.all(done["path_length_m"] >= done["d_start_target_m"] - 10.0)  # no shortcut beats the straight line


def test_the_oracle_scores_an_spl_equal_to_its_completion_and_a_detour_scores_less():
    cfg = make_config(n_obstacles=5)
    seeds = range(2_000_100, 2_000_116)
    df = run_episodes(OraclePolicy(), cfg, 5, seeds, batch_size=16, shortest_paths=True)
    done = df["outcome"] == "success"
    assert df.loc[done, "shortest_path_m"].notna().all()
    assert np.allclose(df.loc[done, "path_length_m"], df.loc[done, "shortest_path_m"])
    summary = summarize(df)
    assert summary.loc[0, "spl"] == pytest.approx(summary.loc[0, "completion_rate"])
    assert "spl" in format_table(summary).splitlines()[0].lower()
    longer = df.assign(path_length_m=df["path_length_m"] * 1.25)
    assert spl(longer) == pytest.approx(summary.loc[0, "completion_rate"] / 1.25)


# ----------------------------------------------------------------- moving boxes: the space-time oracle


def _reset(cfg, seed: int | None = None, scenario: dict | None = None):
    from uavexp.sim import BatchSim, parse_scenario

    sim = BatchSim(cfg, 1)
    scenarios = None if scenario is None else [parse_scenario(scenario, cfg.world)]
    sim.reset_worlds([0], rngs=[np.random.default_rng(seed)], scenarios=scenarios)
    return sim


def _fly_policy(sim, policy) -> dict:
    policy.start(sim, [0])
    for _ in range(sim.max_steps):
        actions, _ = policy.predict(np.zeros((1, sim.obs_dim)))
        res = sim.step(actions)
        if res.terminated[0] or res.truncated[0]:
            break
    return sim.info(0)


def test_space_time_plans_replayed_in_the_sim_never_collide_on_moving_boxes():
    from uavexp.agents.oracle import plan_spacetime, replay_plan
    from uavexp.sim.core import COLLISION, SUCCESS

    cfg = make_config(world="dynamic")
    feasible = 0
    for seed in range(2_000_000, 2_000_030):
        sim = _reset(cfg, seed)
        plan = plan_spacetime(sim, 0)
        if not plan.feasible:
            assert not plan.actions
            continue
        feasible += 1
        assert replay_plan(sim, 0, plan.actions) == SUCCESS
        for k, action in enumerate(plan.actions):
            res = sim.step(np.array([action]))
            assert res.outcome[0] != COLLISION
            if k < len(plan.actions) - 1:
                assert not (res.terminated[0] or res.truncated[0])
        assert res.outcome[0] == SUCCESS
    assert feasible >= 25


def test_on_moving_boxes_feasible_plans_succeed_and_the_oracle_is_a_ceiling_for_the_heuristic():
    from uavexp.agents.heuristic import ClimbCruisePolicy

    cfg = make_config(world="dynamic")
    seeds = range(2_000_000, 2_000_040)
    policy = OraclePolicy()
    df = run_episodes(policy, cfg, 10, seeds, batch_size=40)
    feasible = {2_000_000 + i: plan.feasible for i, plan in policy.info.items()}
    df["feasible"] = df["episode_seed"].map(feasible)
    assert (df["outcome"] != "collision").all()
    assert (df.loc[df["feasible"], "outcome"] == "success").all()
    assert (df.loc[~df["feasible"], "outcome"] != "success").all()
    heuristic = run_episodes(ClimbCruisePolicy(cfg), cfg, 10, seeds, batch_size=40)
    done = set(heuristic.episode_seed[heuristic.outcome == "success"])
    assert done <= set(df.episode_seed[df.outcome == "success"])
    greedy = run_episodes(OraclePolicy(spacetime=False), cfg, 10, seeds, batch_size=40)
    assert set(greedy.episode_seed[greedy.outcome == "success"]) <= set(df.episode_seed[df.outcome == "success"])


#: A wall taller than the airspace across the whole map at x = 490-510 but for a gap at y = 450-550, which a
#: box sliding along +y at 0.5 m/s fills at first: the UAV, just in front of the gap, must wait for it to pass.
GAP = {
    "start": [480.0, 500.0, 50.0],
    "target": [560.0, 500.0, 50.0],
    "charging_station": [900.0, 900.0, 50.0],
    "obstacles": [
        [490.0, 0.0, 20.0, 450.0, 200.0],
        [490.0, 550.0, 20.0, 450.0, 200.0],
        [485.0, 455.0, 30.0, 90.0, 200.0],
    ],
    "obstacle_velocities": [[0.0, 0.0], [0.0, 0.0], [0.0, 0.5]],
    "battery": 1.0,
}


def test_a_box_to_wait_for_defeats_the_greedy_oracle_but_not_the_space_time_one():
    cfg = make_config(n_obstacles=3)
    assert not plan_episode(_reset(cfg, scenario=GAP), 0).feasible  # on the boxes as they are, no way through
    greedy = OraclePolicy(spacetime=False)
    assert _fly_policy(_reset(cfg, scenario=GAP), greedy)["outcome"] != "success"
    policy = OraclePolicy()
    info = _fly_policy(_reset(cfg, scenario=GAP), policy)
    assert info["outcome"] == "success" and policy.replans == 1 and policy.info[0].feasible
    # The gap's free side starts at its lowest node, y = 460, 4 strides aside, and the box's face passes it at
    # t = 10 s: the UAV moves into the wall (x = 490) at step 11 at the earliest, then needs 6 strides along x
    # and 4 back to y = 500 (to x = 550, on the target's 10 m ball: the sim's success, one step before the
    # plan's end at x = 560, as the search leaves the ball's surface out). It waits (flying back and forth,
    # cheaper than hovering) 5 steps or more beyond the 16 moves of a way with no box in the gap.
    plan = policy.info[0]
    assert plan.moves >= 11 + 7 + 4 and info["distance_m"] >= (11 + 6 + 4) * 10.0 > 16 * 10.0


@pytest.mark.parametrize("world", ["urban10", "windy"])
def test_on_static_boxes_the_plans_and_records_are_the_greedy_oracles(world):
    cfg = make_config(world=world)
    n = cfg.world.n_obstacles
    seeds = range(2_000_200, 2_000_216)
    new, old = OraclePolicy(), OraclePolicy(spacetime=False)
    pd_new = run_episodes(new, cfg, n, seeds, batch_size=16)
    pd_old = run_episodes(old, cfg, n, seeds, batch_size=16)
    assert pd_new.equals(pd_old)
    assert new.replans == 0 and not any(new.exact.values())
    assert all(new.info[i].actions == old.info[i].actions for i in old.info)


def test_a_target_the_lattice_misses_at_the_wall_is_reached_by_the_clipped_move():
    # The lattice through y = 100.5 has no node within 10 m of the target; the last move, +y clipped at the
    # wall y = 1000, arrives (90 strides across in y, the last one 9.5 m).
    scenario = {**BASE, "start": [100, 100.5, 50], "target": [105, 999.9, 50], "obstacles": []}
    plan, info, steps = fly(scenario)
    assert plan.feasible and not plan.charge_first and plan.shortfall_m == pytest.approx(0.5)
    assert info["outcome"] == "success" and steps == 90
    assert info["distance_m"] == pytest.approx(plan.length_m(10.0))


def test_a_station_entered_by_a_clipped_move_charges_and_the_flight_goes_on_from_the_wall():
    # 10 % of the battery lasts 30 moves: the station at the wall first (entered by a clipped +y move), then
    # the target from the clipped position y = 1000, on the lattice through it.
    scenario = {
        "start": [100, 980.5, 50],
        "target": [900, 1000, 50],
        "charging_station": [105, 999.9, 50],
        "obstacles": [],
        "battery": 0.1,
    }
    plan, info, steps = fly(scenario)
    assert plan.feasible and plan.charge_first
    assert info["outcome"] == "success" and info["charges"] == 1 and steps == plan.moves


def test_the_oracle_completes_the_multi_cs_world_whose_target_lies_beyond_the_lattice():
    # Benchmark test world 8,000,110 (multi_cs): the target at y = 999.1 m, no lattice node within its ball.
    # Learned policies completed it; the oracle, before it entered goals by clipped moves, did not.
    from gymnasium.utils import seeding

    from uavexp import api
    from uavexp.agents.oracle import replay_plan
    from uavexp.sim import BatchSim
    from uavexp.sim.core import OUTCOMES

    cfg = api.config(["+experiment=benchmark", "setting=map_aware", "world=multi_cs"]).sim()
    sim = BatchSim(config=cfg, num_worlds=1)
    sim.reset_worlds([0], rngs=[seeding.np_random(8_000_110)[0]])
    plan = plan_episode(sim, 0)
    assert plan.feasible and OUTCOMES[replay_plan(sim, 0, plan.actions)] == "success"
