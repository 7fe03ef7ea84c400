"""The world families beyond the paper (grid_city, dynamic, windy, multi_cs): physics against hand-computed
numbers and the scenario contract. The oracle on crafted worlds of each family: tests/agents/test_oracle_families.py."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import (
    BACKWARD,
    DOWN,
    ENV_ID,
    FORWARD,
    HOVER,
    LEFT,
    PAPER_CAPACITY_J,
    UP,
    make_env,
    ref_rotor_power,
    reset_to,
    scenario,
)

from uavexp.sim.config import WorldConfig
from uavexp.sim.geometry import move_boxes
from uavexp.sim.presets import load
from uavexp.sim.wind import Gusts
from uavexp.sim.world import parse_scenario, sample_scenario

FAMILIES = ("grid_city", "dense30", "dynamic", "windy", "multi_cs")


# ------------------------------------------------------------------ wind


@pytest.mark.parametrize(
    ("action", "airspeed"),
    [
        (FORWARD, 15.0),  # flying +x into a 5 m/s wind from +x: 15 m/s of air
        (BACKWARD, 5.0),  # with the wind: 5 m/s
        (HOVER, 5.0),  # hovering in it: the wind's speed
        (LEFT, math.sqrt(10.0**2 + 5.0**2)),  # across it
        (UP, math.sqrt(10.0**2 + 5.0**2)),  # climbing: the ground velocity is vertical
        (DOWN, math.sqrt(10.0**2 + 5.0**2)),
    ],
)
def test_a_wind_drains_each_action_at_its_airspeed(action, airspeed):
    env = make_env()
    reset_to(env, wind=[-5.0, 0.0, 0.0], battery=1.0)
    _, _, _, _, info = env.step(action)
    assert info["energy_used_j"] == pytest.approx(ref_rotor_power(airspeed), rel=1e-12)
    assert info["wind"] == [-5.0, 0.0, 0.0]
    assert info["battery"] == pytest.approx(1.0 - ref_rotor_power(airspeed) / PAPER_CAPACITY_J, rel=1e-12)


def test_headwind_and_tailwind_cost_more_than_still_air_at_the_papers_speed_and_the_climb_term_stays():
    env = make_env(climb_power=True)
    still = ref_rotor_power(10.0)
    reset_to(env, wind=[3.0, 0.0, 0.0], battery=1.0)
    assert env.step(FORWARD)[4]["energy_used_j"] == pytest.approx(ref_rotor_power(7.0))  # tailwind: 7 m/s of air
    reset_to(env, wind=[3.0, 0.0, 0.0], battery=1.0)
    assert env.step(BACKWARD)[4]["energy_used_j"] == pytest.approx(ref_rotor_power(13.0))  # headwind: 13 m/s
    assert ref_rotor_power(13.0) > still and ref_rotor_power(7.0) > still  # P(V) is lowest near 10 m/s
    reset_to(env, wind=[3.0, 0.0, 0.0], battery=1.0)
    climb = 20.0 * 10.0  # W·v_climb, unchanged by the wind
    assert env.step(UP)[4]["energy_used_j"] == pytest.approx(ref_rotor_power(math.sqrt(109.0)) + climb)


def test_without_wind_the_info_says_zeros_and_the_drain_is_the_papers():
    env = make_env()
    _, info = reset_to(env, battery=1.0)
    assert info["wind"] == [0.0, 0.0, 0.0]
    assert env.step(FORWARD)[4]["energy_used_j"] == pytest.approx(ref_rotor_power(10.0), rel=1e-12)


def test_windy_worlds_draw_a_horizontal_wind_in_the_configured_range():
    world = WorldConfig(**load("world", "windy"))
    speeds, angles = [], []
    for seed in range(200):
        w = sample_scenario(np.random.default_rng(seed), world).wind
        assert w is not None and w[2] == 0.0
        speeds.append(math.hypot(w[0], w[1]))
        angles.append(math.atan2(w[1], w[0]))
    assert min(speeds) >= 2.0 and max(speeds) <= 8.0 and max(speeds) - min(speeds) > 4.0
    assert np.histogram(angles, bins=4, range=(-math.pi, math.pi))[0].min() > 25  # every direction


# ------------------------------------------------------------------ gusts

GROUND_VELOCITY = {FORWARD: [10.0, 0, 0], BACKWARD: [-10.0, 0, 0], LEFT: [0, 10.0, 0], HOVER: [0, 0, 0]}


def test_gusts_drain_each_step_at_the_airspeed_in_the_wind_plus_that_steps_gust():
    env = make_env()
    reset_to(env, wind=[-5.0, 0.0, 0.0], wind_gusts={"std_mps": 3.0, "time_s": 4.0, "seed": 5}, battery=1.0)
    gusts = Gusts(3.0, 4.0, 5).sequence(steps=6, dt_s=1.0)
    assert np.abs(gusts[:, :2]).min() > 0.05  # gusts that change the airspeed
    used = 0.0
    for t, action in enumerate([FORWARD, HOVER, LEFT, BACKWARD, FORWARD, HOVER]):
        info = env.step(action)[4]
        air = np.array(GROUND_VELOCITY[action]) - (np.array([-5.0, 0.0, 0.0]) + gusts[t])
        used += ref_rotor_power(float(np.linalg.norm(air)))
        assert info["energy_used_j"] == pytest.approx(used, rel=1e-12)
        assert info["wind"] == [-5.0, 0.0, 0.0]  # the episode's wind; the gust is on top of it
    reset_to(env, wind=[-5.0, 0.0, 0.0], wind_gusts={"std_mps": 0.0, "time_s": 4.0, "seed": 5}, battery=1.0)
    assert env.step(FORWARD)[4]["energy_used_j"] == pytest.approx(ref_rotor_power(15.0), rel=1e-12)  # σ = 0: steady


def test_gusts_are_stationary_with_the_configured_spread_and_correlation_time():
    g = np.array([Gusts(2.0, 5.0, seed).sequence(steps=60, dt_s=1.0)[:, 0] for seed in range(2000)])  # (seed, t)
    assert g[:, 0].std() == pytest.approx(2.0, rel=0.06) and g[:, 59].std() == pytest.approx(2.0, rel=0.06)
    for lag in (1, 5):
        assert np.corrcoef(g[:, 10], g[:, 10 + lag])[0, 1] == pytest.approx(math.exp(-lag / 5.0), abs=0.05)


def test_a_gusty_world_draws_its_gusts_and_the_papers_worlds_and_windy_draw_none():
    gusty = WorldConfig(**{**load("world", "windy"), "wind_gust_std_mps": 2.0, "wind_gust_time_s": 3.0})
    drawn = [sample_scenario(np.random.default_rng(seed), gusty).wind_gusts for seed in range(3)]
    assert all(d is not None and (d.std_mps, d.time_s) == (2.0, 3.0) for d in drawn)
    assert len({d.seed for d in drawn if d is not None}) == 3
    for family in ("urban5", "windy"):
        world = WorldConfig(**load("world", family))
        assert sample_scenario(np.random.default_rng(0), world).wind_gusts is None
    steady = sample_scenario(np.random.default_rng(4), WorldConfig(**load("world", "windy")))
    with_gusts = sample_scenario(np.random.default_rng(4), gusty)
    np.testing.assert_array_equal(steady.obstacles, with_gusts.obstacles)  # gusts drawn last: the rest unchanged
    np.testing.assert_array_equal(steady.wind, with_gusts.wind)


def test_a_gusty_episode_replays_from_its_scenario():
    env = gym.make(ENV_ID, world="gusty")
    env.reset(seed=3)
    spec = env.unwrapped.scenario
    assert set(spec["wind_gusts"]) == {"std_mps", "time_s", "seed"} and spec["wind_gusts"]["std_mps"] > 0
    actions = np.random.default_rng(0).integers(0, 7, 40)

    def batteries():
        out = []
        for a in actions:
            *_, te, tr, info = env.step(int(a))
            out.append(info["battery"])
            if te or tr:
                break
        return out

    first = batteries()
    env.reset(options={"scenario": spec})
    assert batteries() == first


@pytest.mark.parametrize(
    ("gusts", "field"),
    [
        ({"std_mps": 1.0, "time_s": 5.0}, "scenario.wind_gusts"),
        ("strong", "scenario.wind_gusts"),
        ({"std_mps": -1.0, "time_s": 5.0, "seed": 0}, "scenario.wind_gusts.std_mps"),
        ({"std_mps": 1.0, "time_s": 0.0, "seed": 0}, "scenario.wind_gusts.time_s"),
        ({"std_mps": 1.0, "time_s": math.inf, "seed": 0}, "scenario.wind_gusts.time_s"),
        ({"std_mps": 1.0, "time_s": 5.0, "seed": 1.5}, "scenario.wind_gusts.seed"),
    ],
)
def test_bad_gusts_are_value_errors_naming_the_field(gusts, field):
    with pytest.raises(ValueError, match=field):
        reset_to(make_env(), wind_gusts=gusts)


# ----------------------------------------------------------- moving boxes

#: A 20 m box 30 m ahead (+x) of a UAV hovering at (100, 100, 50), closing in at 4 m/s.
APPROACH = {
    "start": [100.0, 100.0, 50.0],
    "obstacles": [[130.0, 80.0, 20.0, 40.0, 100.0]],
    "obstacle_velocities": [[-4.0, 0.0]],
    "battery": 1.0,
}


def test_a_moving_box_reaches_a_hovering_uav_on_the_step_its_face_passes_it():
    env = make_env()
    reset_to(env, **APPROACH)
    # The face is at 130 - 4k after step k: still ahead at k = 7 (102 m), past the UAV at k = 8 (98 m).
    for k in range(1, 8):
        _, _, terminated, _, info = env.step(HOVER)
        assert not terminated and env.sim.boxes[0, 0, 0] == pytest.approx(130.0 - 4.0 * k), k
    _, _, terminated, _, info = env.step(HOVER)
    assert terminated and info["outcome"] == "collision"


def test_the_boxes_move_before_the_uav_so_stepping_into_their_new_place_collides():
    env = make_env()
    # The UAV at x = 100 moves +x by 10 m; the box's face moves from 115 to 109 first: the move ends inside it.
    reset_to(env, **{**APPROACH, "obstacles": [[115.0, 80.0, 20.0, 40.0, 100.0]], "obstacle_velocities": [[-6, 0]]})
    assert env.step(FORWARD)[4]["outcome"] == "collision"
    # Standing still, it is 9 m clear of it.
    reset_to(env, **{**APPROACH, "obstacles": [[115.0, 80.0, 20.0, 40.0, 100.0]], "obstacle_velocities": [[-6, 0]]})
    assert env.step(HOVER)[4]["outcome"] is None


@pytest.mark.parametrize(
    ("row", "velocity", "after", "velocity_after"),
    [
        ([10.0, 500.0, 20.0, 20.0, 50.0], [-15.0, 0.0], [5.0, 500.0, 25.0, 520.0], [15.0, 0.0]),  # x = 0: 5 m back
        ([970.0, 500.0, 20.0, 20.0, 50.0], [12.0, 0.0], [978.0, 500.0, 998.0, 520.0], [-12.0, 0.0]),  # x = 1000
        ([500.0, 5.0, 20.0, 20.0, 50.0], [0.0, -7.0], [500.0, 2.0, 520.0, 22.0], [0.0, 7.0]),  # y = 0
        ([500.0, 975.0, 20.0, 20.0, 50.0], [3.0, 6.0], [503.0, 979.0, 523.0, 999.0], [3.0, -6.0]),  # y = 1000
        ([500.0, 500.0, 20.0, 20.0, 50.0], [3.0, -4.0], [503.0, 496.0, 523.0, 516.0], [3.0, -4.0]),  # inside
    ],
)
def test_moving_boxes_reflect_off_the_airspaces_sides(row, velocity, after, velocity_after):
    env = make_env()
    reset_to(env, start=[100.0, 100.0, 80.0], obstacles=[row], obstacle_velocities=[velocity])
    env.step(HOVER)
    np.testing.assert_allclose(env.sim.boxes[:4, 0, 0], after)
    np.testing.assert_allclose(env.sim.box_vel[:, 0, 0], velocity_after)
    assert env.sim.boxes[4, 0, 0] == 50.0


def test_dynamic_worlds_move_the_configured_share_of_boxes_at_speeds_in_range():
    world = WorldConfig(**load("world", "dynamic"))
    for seed in range(20):
        v = sample_scenario(np.random.default_rng(seed), world).obstacle_velocities
        assert v is not None and v.shape == (10, 2)
        speed = np.hypot(v[:, 0], v[:, 1])
        assert (speed > 0).sum() == 5
        assert ((speed[speed > 0] >= 1.0) & (speed[speed > 0] <= 5.0)).all()


def test_move_boxes_leaves_its_inputs_alone():
    boxes = np.array([10.0, 0.0, 30.0, 20.0, 50.0]).reshape(5, 1, 1)
    vel = np.array([-15.0, 0.0]).reshape(2, 1, 1)
    move_boxes(boxes, vel, 1.0, 1000.0)
    assert boxes[0, 0, 0] == 10.0 and vel[0, 0, 0] == -15.0


# --------------------------------------------------------- several stations

TWO_STATIONS = {
    "start": [500.0, 500.0, 80.0],
    "target": [900.0, 900.0, 80.0],
    "charging_stations": [[100.0, 500.0, 80.0], [560.0, 500.0, 80.0]],  # 400 m and 60 m away
    "battery": 0.05,  # 150 m of range: charge first
}


def test_the_charge_goal_is_the_nearer_station_and_cs_rel_points_at_it():
    env = make_env()
    obs, info = env.reset(
        options={"scenario": {k: v for k, v in {**scenario(), **TWO_STATIONS}.items() if k != "charging_station"}}
    )
    assert info["task"] == "charge"
    np.testing.assert_allclose(env.sim.cs[0], [560.0, 500.0, 80.0])
    layout = dict(env.sim.layout)
    at = sum(n for name, n in env.sim.layout[: [name for name, _ in env.sim.layout].index("cs_rel")])
    np.testing.assert_allclose(obs[at : at + layout["cs_rel"]], np.array([60.0, 0.0, 0.0]) / 1000.0, atol=1e-7)
    for _ in range(5):  # 50 m: within the 10 m goal radius
        info = env.step(FORWARD)[4]
    assert info["charges"] == 1 and info["battery"] == 1.0 and info["task"] == "target"


def test_arriving_at_any_station_charges_even_the_one_not_chosen():
    env = make_env()
    spec = {**{k: v for k, v in scenario().items() if k != "charging_station"}, **TWO_STATIONS}
    spec["charging_stations"] = [[560.0, 500.0, 80.0], [440.0, 500.0, 80.0]]  # equally far: the first is chosen
    env.reset(options={"scenario": spec})
    np.testing.assert_allclose(env.sim.cs[0], [560.0, 500.0, 80.0])
    for _ in range(5):
        info = env.step(BACKWARD)[4]
    assert info["charges"] == 1 and info["battery"] == 1.0


def test_the_planner_chooses_the_station_by_path_not_by_straight_line():
    # The near station sits behind a tall wall; the planner's path to it is longer than to the far one.
    spec = {**{k: v for k, v in scenario().items() if k != "charging_station"}, **TWO_STATIONS}
    spec["charging_stations"] = [[580.0, 500.0, 80.0], [400.0, 500.0, 80.0]]
    spec["obstacles"] = [[530.0, 0.0, 20.0, 1000.0, 170.0]]  # taller than the airspace, across the map
    euclid = make_env()
    euclid.reset(options={"scenario": spec})
    np.testing.assert_allclose(euclid.sim.cs[0], [580.0, 500.0, 80.0])
    planner = make_env(metric="planner")
    planner.reset(options={"scenario": spec})
    np.testing.assert_allclose(planner.sim.cs[0], [400.0, 500.0, 80.0])


def test_multi_cs_worlds_place_every_station_in_free_space():
    world = WorldConfig(**load("world", "multi_cs"))
    env = gym.make(ENV_ID, world="multi_cs")
    for seed in range(10):
        s = sample_scenario(np.random.default_rng(seed), world)
        assert s.charging_stations.shape == (3, 3)
        parse_scenario(s.to_dict() | {"battery": 1.0}, world)  # every station outside the boxes
        env.reset(seed=seed)
        sim = env.unwrapped.sim
        assert any(np.allclose(sim.cs[0], c) for c in sim.stations[0])


# ------------------------------------------------------------- grid city


def test_grid_city_is_blocks_between_streets_with_buildings_taller_than_the_airspace():
    world = WorldConfig(**load("world", "grid_city"))
    for seed in range(20):
        s = sample_scenario(np.random.default_rng(seed), world)
        o = s.obstacles
        assert 36 <= len(o) <= 40 and (o[:, 2:4] == 100.0).all()
        x0, y0, x1, y1 = o[:, 0], o[:, 1], o[:, 0] + o[:, 2], o[:, 1] + o[:, 3]
        assert (x0 >= 30.0).all() and (x1 <= 1000.0).all() and (y0 >= 30.0).all() and (y1 <= 1000.0).all()
        overlap = (
            (x0[:, None] < x1[None]) & (x0[None] < x1[:, None]) & (y0[:, None] < y1[None]) & (y0[None] < y1[:, None])
        )
        assert not (overlap & ~np.eye(len(o), dtype=bool)).any()
        for edges in (np.unique(x0), np.unique(y0)):  # streets between neighbouring blocks: 30-60 m
            gaps = np.diff(edges) - 100.0
            assert ((gaps >= 30.0 - 1e-9) & (gaps <= 60.0 + 1e-9)).all()
        tall = o[:, 4] > world.h_max_m
        assert tall.sum() == round(0.3 * len(o))
        assert ((o[~tall, 4] >= 20.0) & (o[~tall, 4] <= 160.0)).all()
        parse_scenario(s.to_dict() | {"battery": 1.0}, world)  # start, target, station in free space


def test_grid_city_keeps_n_obstacles_buildings_when_overridden():
    env = gym.make(ENV_ID, world="grid_city", n_obstacles=10)
    env.reset(seed=0)
    assert env.unwrapped.sim.scenario(0).obstacles.shape == (10, 5)


def test_a_building_taller_than_the_airspace_cannot_be_flown_over():
    env = make_env()
    reset_to(env, start=[100.0, 500.0, 160.0], obstacles=[[105.0, 0.0, 20.0, 1000.0, 170.0]])
    assert env.step(FORWARD)[4]["outcome"] == "collision"  # at the ceiling, 160 m < 170 m
    reset_to(env, start=[100.0, 500.0, 160.0], obstacles=[[105.0, 0.0, 20.0, 1000.0, 160.0]])
    assert env.step(FORWARD)[4]["outcome"] is None  # at roof height: over it


# ------------------------------------------------------- scenario contract


@pytest.mark.parametrize("family", ["urban5", *FAMILIES])
def test_the_scenario_replays_the_episode(family):
    env = gym.make(ENV_ID, world=family)
    actions = np.random.default_rng(0).integers(0, 7, 400)

    def fly(options):
        _, info = env.reset(seed=11, options=options)
        infos = [info]
        for a in actions:
            *_, te, tr, info = env.step(a)
            infos.append(info)
            if te or tr:
                break
        return infos

    first = fly(None)
    spec = env.unwrapped.scenario
    assert spec == env.unwrapped.scenario  # the episode's, unchanged by its steps
    again = fly({"scenario": spec})
    assert [i["position"] for i in first] == [i["position"] for i in again]
    assert first[-1]["outcome"] == again[-1]["outcome"] and first[-1]["wind"] == again[-1]["wind"]
    assert [i["battery"] for i in first] == pytest.approx([i["battery"] for i in again], rel=1e-12)
    keys = set(spec)
    assert {"start", "target", "obstacles", "battery"} <= keys
    assert ("charging_stations" in keys) == (family == "multi_cs") and ("charging_station" in keys) != (
        family == "multi_cs"
    )
    assert ("wind" in keys) == (family == "windy")
    assert ("obstacle_velocities" in keys) == (family == "dynamic")


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"wind": [1.0, 2.0]}, "scenario.wind"),
        ({"wind": "strong"}, "scenario.wind"),
        ({"wind": [1.0, math.nan, 0.0]}, "scenario.wind"),
        ({"obstacle_velocities": [[1.0, 0.0]]}, "scenario.obstacle_velocities"),  # no obstacles
        ({"obstacles": [[200, 200, 20, 20, 50]], "obstacle_velocities": [[1.0]]}, "scenario.obstacle_velocities[0]"),
        ({"obstacles": [[200, 200, 20, 20, 50]], "obstacle_velocities": 3}, "scenario.obstacle_velocities"),
        ({"charging_stations": [[100.0, 100.0, 80.0]]}, "scenario.charging_stations"),  # both given
    ],
)
def test_bad_family_keys_are_value_errors_naming_the_field(override, field):
    env = make_env()
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        env.reset(options={"scenario": scenario(**override)})


@pytest.mark.parametrize(
    ("stations", "field"),
    [
        ([], "scenario.charging_stations"),
        ([[100.0, 100.0]], "scenario.charging_stations[0]"),
        ([[100.0, 100.0, 80.0], [100.0, 100.0, 500.0]], "scenario.charging_stations[1]"),
        ([[210.0, 210.0, 10.0]], "scenario.charging_stations[0]"),  # inside the box
        ("here", "scenario.charging_stations"),
    ],
)
def test_bad_station_lists_are_value_errors_naming_the_station(stations, field):
    env = make_env()
    spec = {k: v for k, v in scenario(obstacles=[[200, 200, 20, 20, 50]]).items() if k != "charging_station"}
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        env.reset(options={"scenario": {**spec, "charging_stations": stations}})


def test_an_unknown_family_is_a_value_error_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"world=.*grid_city.*windy"):
        gym.make(ENV_ID, world="hurricane")
