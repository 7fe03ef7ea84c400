"""The oracle on crafted worlds of each family beyond the paper: least energy in a wind, the cheapest of several
stations, around buildings taller than the airspace, replanning around moving boxes; and the oracle and the
heuristic on every family."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BACKWARD, LEFT, PAPER_CAPACITY_J, RIGHT, UP, ref_rotor_power

from uavexp.agents.oracle import OraclePolicy, plan_episode
from uavexp.sim.config import make_config
from uavexp.sim.core import BatchSim
from uavexp.sim.world import parse_scenario

FAMILIES = ("grid_city", "dense30", "dynamic", "windy", "multi_cs")


def _sim(spec: dict, **kwargs) -> BatchSim:
    cfg = make_config(**kwargs)
    sim = BatchSim(cfg, 1)
    sim.reset_worlds([0], rngs=[np.random.default_rng(0)], scenarios=[parse_scenario(spec, cfg.world)])
    return sim


def _fly(sim: BatchSim, plan_or_policy) -> dict:
    policy = plan_or_policy
    if not isinstance(policy, OraclePolicy):
        actions = list(policy.actions)
        for a in actions:
            res = sim.step(np.array([a]))
            if res.terminated[0] or res.truncated[0]:
                break
        return sim.info(0)
    policy.start(sim, [0])
    for _ in range(sim.max_steps):
        a, _ = policy.predict(np.zeros((1, sim.obs_dim)))
        res = sim.step(a)
        if res.terminated[0] or res.truncated[0]:
            break
    return sim.info(0)


#: A wall 20 m thick and 115 m tall across y = 0-550 between start and target: around it is 2 x 6 sideways
#: moves, over it 2 x 7 vertical ones.
WALL = {
    "start": [100.0, 500.0, 50.0],
    "target": [300.0, 500.0, 50.0],
    "charging_station": [900.0, 900.0, 50.0],
    "obstacles": [[190.0, 0.0, 20.0, 550.0, 115.0]],
    "battery": 1.0,
}


def test_in_still_air_the_oracle_takes_the_fewest_moves_around_the_wall():
    plan = plan_episode(_sim(WALL), 0)
    assert plan.feasible and UP not in plan.actions and plan.actions.count(LEFT) == 6


def test_in_a_wind_the_oracle_minimises_energy_and_flies_over_the_wall_instead():
    wind = [0.0, 8.0, 0.0]
    sideways = ref_rotor_power(2.0) + ref_rotor_power(18.0)  # +y with the wind, -y against it
    vertical = 2 * ref_rotor_power(math.hypot(10.0, 8.0))
    assert 6 * sideways > 7 * vertical  # the premise: more moves over the wall, less energy
    sim = _sim({**WALL, "wind": wind})
    plan = plan_episode(sim, 0)
    assert plan.feasible and plan.actions.count(UP) == 7 and LEFT not in plan.actions
    costs = sim.action_energies_j(0)
    planned = float(sum(costs[a] for a in plan.actions))
    info = _fly(sim, plan)
    assert info["outcome"] == "success" and info["energy_used_j"] == pytest.approx(planned, rel=1e-12)
    # The fewest-moves path around the wall costs more in this wind.
    around = plan_episode(_sim(WALL), 0)
    assert float(sum(costs[a] for a in around.actions)) > planned


def test_a_headwind_turns_a_direct_flight_into_a_charging_detour_for_the_oracle():
    spec = {
        "start": [100.0, 500.0, 50.0],
        "target": [900.0, 500.0, 50.0],
        "charging_station": [300.0, 500.0, 50.0],
        "obstacles": [],
        "battery": 0.3,  # 900 m of range at 10 m/s in still air: enough for the 790 m flight
    }
    assert not plan_episode(_sim(spec), 0).charge_first
    sim = _sim({**spec, "wind": [-8.0, 0.0, 0.0]})  # 18 m/s of air: 79 moves need more than the battery
    assert 79 * ref_rotor_power(18.0) > 0.3 * PAPER_CAPACITY_J
    plan = plan_episode(sim, 0)
    assert plan.feasible and plan.charge_first
    info = _fly(sim, plan)
    assert info["outcome"] == "success" and info["charges"] == 1


def test_the_oracle_picks_the_station_whose_detour_costs_least():
    spec = {
        "start": [500.0, 500.0, 50.0],
        "target": [900.0, 500.0, 50.0],
        # Nearer the start but behind it; farther but on the way.
        "charging_stations": [[440.0, 500.0, 50.0], [600.0, 500.0, 50.0]],
        "obstacles": [],
        "battery": 0.05,
    }
    sim = _sim(spec)
    plan = plan_episode(sim, 0)
    assert plan.charge_first and BACKWARD not in plan.actions and len(plan.actions) == 39
    assert _fly(sim, plan)["outcome"] == "success"


def test_the_oracle_goes_around_a_building_taller_than_the_airspace():
    spec = {**WALL, "obstacles": [[190.0, 0.0, 20.0, 550.0, 170.0]], "start": [100.0, 500.0, 160.0]}
    spec["target"] = [300.0, 500.0, 160.0]
    sim = _sim(spec)
    plan = plan_episode(sim, 0)
    assert plan.feasible and UP not in plan.actions and plan.actions.count(LEFT) == 6
    assert _fly(sim, plan)["outcome"] == "success"


def test_the_oracle_replans_around_a_box_that_moves_into_its_path():
    # A box sliding across the straight path; the oracle's first plan flies straight through its future place.
    spec = {
        "start": [100.0, 500.0, 50.0],
        "target": [400.0, 500.0, 50.0],
        "charging_station": [900.0, 900.0, 50.0],
        "obstacles": [[240.0, 300.0, 40.0, 40.0, 120.0]],
        "obstacle_velocities": [[0.0, 12.0]],
        "battery": 1.0,
    }
    sim = _sim(spec)
    assert RIGHT not in plan_episode(sim, 0).actions and UP not in plan_episode(sim, 0).actions
    straight = _fly(_sim(spec), plan_episode(_sim(spec), 0))
    assert straight["outcome"] == "collision"
    policy = OraclePolicy()
    info = _fly(sim, policy)
    assert info["outcome"] == "success" and policy.replans >= 1


def test_in_gusts_the_oracle_plans_with_the_episodes_steady_wind():
    gusty = {**WALL, "wind": [4.0, 0.0, 0.0], "wind_gusts": {"std_mps": 2.0, "time_s": 5.0, "seed": 1}}
    steady = {**WALL, "wind": [4.0, 0.0, 0.0]}
    np.testing.assert_array_equal(_sim(gusty).action_energies_j(0), _sim(steady).action_energies_j(0))
    assert plan_episode(_sim(gusty), 0).actions == plan_episode(_sim(steady), 0).actions
    flown = _fly(_sim(gusty), plan_episode(_sim(gusty), 0))
    planned = _fly(_sim(steady), plan_episode(_sim(steady), 0))
    assert flown["outcome"] == planned["outcome"] == "success"
    assert flown["energy_used_j"] != planned["energy_used_j"]  # the gusts change what the plan costs, not the plan


@pytest.mark.parametrize("family", (*FAMILIES, "gusty"))
def test_the_oracle_and_the_heuristic_run_on_every_family(family):
    from uavexp.agents.heuristic import ClimbCruisePolicy
    from uavexp.experiment.evaluate import run_episodes

    cfg = make_config(world=family)
    n = cfg.world.n_obstacles
    oracle = run_episodes(OraclePolicy(), cfg, n, range(1000, 1012), batch_size=12)
    heuristic = run_episodes(ClimbCruisePolicy(cfg), cfg, n, range(1000, 1012), batch_size=12)
    assert len(oracle) == len(heuristic) == 12
    if family not in ("dynamic", "gusty"):  # a ceiling on static boxes in a known wind: the heuristic
        # never completes a world that the oracle cannot
        assert set(heuristic.episode_seed[heuristic.outcome == "success"]) <= set(
            oracle.episode_seed[oracle.outcome == "success"]
        )
    assert (oracle.outcome == "success").mean() >= 0.75
