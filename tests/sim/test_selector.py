"""The task selector: eq. (9) with its metrics, line of sight and δ, the latch, the planner's in-flight switch."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import FORWARD, HOVER, make_env, ref_rotor_power, reset_to
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from uavexp.sim.config import make_config
from uavexp.sim.core import BatchSim
from uavexp.sim.selector import TaskSelector

# start (500, 500, 50), target 400 m east, CS 400 m west: d_t + d_CS = 800 m; a full battery flies 3000 m.
SEL = {
    "start": [500.0, 500.0, 50.0],
    "target": [900.0, 500.0, 50.0],
    "charging_station": [100.0, 500.0, 50.0],
    "obstacles": [],
}


@pytest.mark.parametrize(
    ("battery", "task"), [(0.25, "charge"), (0.8 / 3, "charge"), (0.27, "target"), (1.0, "target")]
)
def test_selector_at_reset(env, battery, task):
    # range 3000 * battery against need 800 m (strict inequality at 0.8/3)
    _, info = env.reset(options={"scenario": {**SEL, "battery": battery}})
    assert info["task"] == task
    obs = env.reset(options={"scenario": {**SEL, "battery": battery}})[0]
    assert obs[23] == (1.0 if task == "target" else 0.0)


def test_selector_penalises_no_line_of_sight(env):
    blocker = [600.0, 450.0, 20.0, 100.0, 100.0]  # taller than the UAV, between UAV and target
    low = [600.0, 450.0, 20.0, 100.0, 40.0]  # lower than the UAV: no effect on LOS
    # 950 m of range: > 800 m with line of sight, < 400 * 1.5 + 400 = 1000 m without
    battery = 950.0 / 3000.0
    assert env.reset(options={"scenario": {**SEL, "battery": battery}})[1]["task"] == "target"
    assert env.reset(options={"scenario": {**SEL, "battery": battery, "obstacles": [low]}})[1]["task"] == "target"
    assert env.reset(options={"scenario": {**SEL, "battery": battery, "obstacles": [blocker]}})[1]["task"] == "charge"
    battery = 1050.0 / 3000.0
    assert env.reset(options={"scenario": {**SEL, "battery": battery, "obstacles": [blocker]}})[1]["task"] == "target"


def test_selector_delta_option():
    blocker = [600.0, 450.0, 20.0, 100.0, 100.0]
    env = make_env(delta=0.0)
    spec = {**SEL, "battery": 950.0 / 3000.0, "obstacles": [blocker]}
    assert env.reset(options={"scenario": spec})[1]["task"] == "target"
    env = make_env(delta=1.0)
    spec = {**SEL, "battery": 1150.0 / 3000.0, "obstacles": [blocker]}
    assert env.reset(options={"scenario": spec})[1]["task"] == "charge"  # needs 1200 m


def test_manhattan_metric_is_more_cautious():
    spec = {
        "start": [500.0, 500.0, 50.0],
        "target": [800.0, 800.0, 50.0],  # euclidean 424.3 m, manhattan 600 m
        "charging_station": [500.0, 200.0, 50.0],  # 300 m either way
        "obstacles": [],
        "battery": 810.0 / 3000.0,  # 810 m of range: > 724.3, < 900
    }
    assert make_env().reset(options={"scenario": spec})[1]["task"] == "target"
    assert make_env(metric="manhattan").reset(options={"scenario": spec})[1]["task"] == "charge"
    assert make_env(selector={"metric": "euclidean"}).reset(options={"scenario": spec})[1]["task"] == "target"


_xyz = st.tuples(st.floats(0.0, 1000.0), st.floats(0.0, 1000.0), st.floats(0.0, 160.0))


@settings(max_examples=100, deadline=None)
@given(_xyz, _xyz, _xyz, st.floats(0.0, 1.0), st.sampled_from(["euclidean", "manhattan"]))
def test_selector_rule_without_obstacles(start, target, cs, battery, metric):
    env = _SELECTOR_ENVS[metric]
    spec = {"start": list(start), "target": list(target), "charging_station": list(cs), "obstacles": [],
            "battery": battery}  # fmt: skip
    _, info = env.reset(options={"scenario": spec})
    dist = math.dist if metric == "euclidean" else (lambda a, b: sum(abs(x - y) for x, y in zip(a, b, strict=True)))
    need = dist(start, target) + dist(start, cs)
    reach = 3000.0 * battery
    assume(abs(reach - need) > 1e-6)
    assert info["task"] == ("target" if reach > need else "charge")


_SELECTOR_ENVS = {m: make_env(metric=m) for m in ("euclidean", "manhattan")}


def _latch_scenario(margin_m: float) -> dict:
    # target and CS both east: each forward move cuts d_t + d_CS by 20 m but costs only 10 m of range
    return {
        "start": [500.0, 500.0, 50.0],
        "target": [900.0, 500.0, 50.0],
        "charging_station": [600.0, 500.0, 50.0],
        "obstacles": [],
        "battery": (500.0 - margin_m) / 3000.0,
    }


def test_latch_keeps_charge_until_charged():
    env = make_env()
    _, info = env.reset(options={"scenario": _latch_scenario(5.0)})
    assert info["task"] == "charge"
    # after one move the rule alone says target (range 485 m > need 480 m); the latch holds charge
    for step in range(8):
        _, _, term, _, info = env.step(FORWARD)
        assert not term
        assert info["task"] == "charge", step
        assert info["charges"] == 0
    _, _, term, _, info = env.step(FORWARD)  # x = 590: within 10 m of the CS
    assert not term and info["charges"] == 1 and info["battery"] == 1.0
    assert info["task"] == "target"


def test_without_latch_the_rule_flips_back_at_once():
    env = make_env(latch=False)
    _, info = env.reset(options={"scenario": _latch_scenario(5.0)})
    assert info["task"] == "charge"
    _, _, _, _, info = env.step(FORWARD)
    assert info["task"] == "target"


def test_target_to_charge_switches_at_any_step():
    env = make_env()
    # range 810 m, need 800 m: target; hovering costs range without changing the need
    _, info = env.reset(options={"scenario": {**SEL, "battery": 810.0 / 3000.0}})
    assert info["task"] == "target"
    tasks = []
    for _ in range(3):
        tasks.append(env.step(HOVER)[4]["task"])
    # one hover costs P(0)/P(10) * 10 m = 13.4 m of range: 810 - 13.4 < 800
    assert tasks == ["charge", "charge", "charge"]


def test_charging_does_not_force_target_when_the_rule_says_charge():
    # 'literal' battery: a full charge flies 317 m, the target is 400 m away
    spec = {
        "start": [95.0, 500.0, 50.0],
        "target": [500.0, 500.0, 50.0],
        "charging_station": [110.0, 500.0, 50.0],
        "obstacles": [],
        "battery": 0.1,
    }
    env = make_env(battery_preset="literal")
    _, info = env.reset(options={"scenario": spec})
    assert info["task"] == "charge"
    _, _, term, _, info = env.step(FORWARD)
    assert not term
    assert info["battery"] == 1.0 and info["charges"] == 1
    assert info["task"] == "charge"  # full, but the target is still out of reach


# ------------------------------------------------------- the selector on arrays


@pytest.mark.parametrize("metric", ["euclidean", "manhattan", "planner"])
def test_start_on_arrays_is_the_task_of_a_reset(metric):
    cfg = make_config(n_obstacles=15, metric=metric)
    n = 32
    sim = BatchSim(cfg, n)
    sim.reset_worlds(range(n), rngs=[np.random.default_rng(i) for i in range(n)])
    assert isinstance(sim.selector, TaskSelector) and sim.selector.planner == (metric == "planner")
    selector = TaskSelector(cfg.selector, cfg.world, sim.energy)
    task = selector.start(sim.pos, sim.target, sim.cs, sim.boxes, sim.battery_j)
    np.testing.assert_array_equal(task, sim.task_target)
    assert 0 < task.sum() < n  # both tasks occur


def test_update_latches_charge_until_charging():
    cfg = make_config()
    selector = TaskSelector(cfg.selector, cfg.world, BatchSim(cfg, 1).energy)
    pos, target = np.array([[500.0, 500, 50]] * 3), np.array([[900.0, 500, 50]] * 3)
    cs = np.array([[100.0, 500, 50]] * 3)
    cols = np.zeros((5, 0, 3))
    full = np.full(3, selector.energy.capacity_j)  # the rule says target in all three
    d_t, d_cs = np.full(3, 400.0), np.full(3, 400.0)
    task_before, charging = np.array([True, False, False]), np.array([False, False, True])
    task = selector.update(task_before, charging, pos, target, cs, cols, full, d_t, d_cs, None)
    assert task.tolist() == [True, False, True]  # the second world is latched to charge: it is not charging


def test_planner_update_switches_to_charge_only_when_the_target_is_out_of_reach():
    cfg = make_config(metric="planner")
    selector = TaskSelector(cfg.selector, cfg.world, BatchSim(cfg, 1).energy)
    pos, target = np.array([[500.0, 500, 50]] * 3), np.array([[900.0, 500, 50]] * 3)  # 39 moves at least
    move = selector.energy.move_energy_j
    battery = np.array([38.0 * move, 39.0 * move, 38.0 * move])
    np.testing.assert_array_equal(selector.out_of_reach(pos, target, battery), [True, False, True])
    cs, cols, unused = np.array([[100.0, 500, 50]] * 3), np.zeros((5, 0, 3)), np.zeros(3)  # the planner's update
    task = selector.update(np.ones(3, bool), np.array([False, False, True]), pos, target, cs, cols, battery,
                           unused, unused, None)  # fmt: skip
    assert task.tolist() == [False, True, True]  # charging sends it back to the target


@pytest.mark.parametrize("replan", [False, True])
def test_a_replanning_planner_switches_to_charge_once_the_target_s_path_no_longer_fits(replan):
    """Target 400 m east (at least 39 moves), station 100 m west; 41 moves of battery left: the L1 bound still
    says reachable, but the target's path 10 % longer does not fit and the station's does."""
    cfg = make_config(metric="planner", replan=replan)
    selector = TaskSelector(cfg.selector, cfg.world, BatchSim(cfg, 1).energy)
    pos, target = np.array([[500.0, 500, 50]] * 3), np.array([[900.0, 500, 50]] * 3)
    cs, cols, unused = np.array([[400.0, 500, 50]] * 3), np.zeros((5, 0, 3)), np.zeros(3)
    move = selector.energy.move_energy_j
    battery = np.array([41.0, 60.0, 70.0]) * move  # tight; the target's path fits; even the path over the top
    assert not selector.out_of_reach(pos, target, battery).any()
    task = selector.update(np.ones(3, bool), np.zeros(3, bool), pos, target, cs, cols, battery, unused, unused, None)
    assert task.tolist() == [not replan, True, True]
    np.testing.assert_array_equal(selector.plan(pos, target, cs, cols, battery), [False, True, True])


def test_replan_is_the_planner_s_decision_on_the_battery_left_and_the_boxes_as_they_are():
    """On random worlds (moving boxes, some above the ceiling) and batteries: the in-flight switch is the
    planner's start decision taken again, whatever the path over the top's shortcut skips."""
    cfg = make_config(n_obstacles=15, metric="planner", replan=True, moving_share=0.5, obstacle_height_max_m=190.0)
    n = 48
    sim = BatchSim(cfg, n)
    sim.reset_worlds(range(n), rngs=[np.random.default_rng(i) for i in range(n)])
    rng = np.random.default_rng(7)
    for _ in range(3):
        sim.step(rng.integers(0, 7, n))
        battery = rng.uniform(0.05, 0.6, n) * sim.energy.capacity_j
        heading = rng.random(n) < 0.8
        got = sim.selector.replans_to_charge(heading, sim.pos, sim.target, sim.cs, sim.boxes, battery)
        plan = sim.selector.plan(sim.pos, sim.target, sim.cs, sim.boxes, battery)
        np.testing.assert_array_equal(got, heading & ~plan)
        assert got.any() and (heading & plan).any()  # both decisions occur


# ------------------------------------------------------- reach: the planner's decision without the map
def test_reach_goes_to_the_target_iff_its_l1_path_fits_in_the_battery():
    cfg = make_config(metric="reach", margin=0.0, climb_power=True)  # a climb costs W·V̄ more than a level move
    selector = TaskSelector(cfg.selector, cfg.world, BatchSim(cfg, 1).energy)
    range_m = 1.0 / selector.range_per_joule  # joules per metre of level flight
    pos = np.array([[500.0, 500, 50]] * 4)
    level, above = np.array([[900.0, 700, 50]] * 2), np.array([[500.0, 500, 150]] * 2)  # 600 m level; 100 m up
    battery = np.array([599.0, 601.0, 100.0 * selector.climb_factor - 1, 100.0 * selector.climb_factor + 1])
    task = selector.start(pos, np.concatenate([level, above]), pos, np.zeros((5, 0, 4)), battery * range_m)
    assert task.tolist() == [False, True, False, True]
    assert selector.climb_factor > 1.0  # a metre of climb costs more than a metre of level flight
    wide = TaskSelector(make_config(metric="reach", margin=0.1).selector, cfg.world, selector.energy)
    assert wide.start(pos[:1], level[:1], pos[:1], np.zeros((5, 0, 1)), np.array([650.0 * range_m])).tolist() == [
        False
    ]  # 600 m, 10% longer: 660 m do not fit in 650


@pytest.mark.parametrize("wind_aware", [False, True])
def test_a_wind_aware_reach_counts_the_headwind_and_its_target_is_one_the_uav_reaches(wind_aware):
    """40 moves into an 8 m/s headwind (18 m/s of air, P(18) per move by the reference formula). On 105 % of that
    energy both selectors say target, and flying there arrives; on 90 % flying there runs dry: the wind-aware one
    says charge, the still-air one (which counts P(10) per move) still says target."""
    headwind = 40 * ref_rotor_power(18.0)  # joules, Δt = 1 s
    env = make_env(metric="reach", margin=0.0, wind_aware=wind_aware, battery_preset="paper")
    capacity = env.sim.energy.capacity_j
    assert ref_rotor_power(18.0) > ref_rotor_power(10.0) / 0.9  # the headwind costs more than 90 % can pay
    for share, says_target in ((1.05, True), (0.9, not wind_aware)):
        b = share * headwind / capacity
        _, info = reset_to(env, target=[900.0, 500.0, 80.0], wind=[-8.0, 0.0, 0.0], battery=b)
        assert (info["task"] == "target") is says_target, (share, info["task"])
        outcome = None
        while outcome is None:
            _, _, _, _, info = env.step(FORWARD)
            outcome = info["outcome"]
        assert outcome == ("success" if share > 1 else "low_battery"), (share, outcome)
    for share in (0.95, 1.05):  # in still air both count P(10) per move: 400 m of a 3000 m battery
        _, info = reset_to(env, target=[900.0, 500.0, 80.0], wind=[0.0, 0.0, 0.0], battery=share * 400 / 3000)
        assert (info["task"] == "target") is (share > 1), share


@pytest.mark.parametrize("observation", ["default", "lookahead", "memory", "hinted"])
def test_reach_never_reads_the_map(monkeypatch, observation):
    """No lattice (the planner, its distance fields, the oracle, the shortest paths) and no line of sight (eq. 9's
    rule) is built for an env with the reach selector and a map-free observation: either fails the test."""
    import uavexp.sim.paths as paths
    import uavexp.sim.planner as planner
    import uavexp.sim.selector as selector_module

    def refuse(*args, **kwargs):
        raise AssertionError("the reach selector asked for the map")

    monkeypatch.setattr(planner.Grid, "__init__", refuse)
    monkeypatch.setattr(paths.GoalDistances, "__init__", refuse)  # the guided block's and geodesic reward's paths
    monkeypatch.setattr(selector_module, "plan_task", refuse)
    monkeypatch.setattr(TaskSelector, "rule", refuse)
    cfg = make_config(n_obstacles=10, metric="reach", observation=observation)
    sim = BatchSim(cfg, 16)
    sim.reset_worlds(range(16), rngs=[np.random.default_rng(i) for i in range(16)])
    rng = np.random.default_rng(0)
    for _ in range(50):
        sim.step(rng.integers(0, 7, size=16))
    assert 0 < sim.task_target.sum() <= 16
    with pytest.raises(AssertionError, match="asked for the map"):  # the guard works: the planner trips it
        BatchSim(make_config(n_obstacles=10, metric="planner"), 2).reset_worlds(
            range(2), rngs=[np.random.default_rng(i) for i in range(2)]
        )
    with pytest.raises(AssertionError, match="asked for the map"):  # and so does the map-reading observation
        BatchSim(make_config(n_obstacles=10, metric="reach", observation="guided"), 2).reset_worlds(
            range(2), rngs=[np.random.default_rng(i) for i in range(2)]
        )
