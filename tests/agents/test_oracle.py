"""The oracle planner on hand-built scenarios with known shortest paths, and on random worlds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uavexp  # noqa: F401
from uavexp.agents.oracle import OraclePolicy, plan_episode
from uavexp.evaluate import format_table, run_episodes, spl, summarize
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
