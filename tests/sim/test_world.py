"""World sampling and validation of explicit scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import as_boxes, make_env, ref_inside, scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavexp.sim.config import WorldConfig
from uavexp.sim.world import SCENARIO_KEYS, Scenario, parse_scenario, sample_obstacles, sample_scenario

WORLD = WorldConfig()
_ENV = make_env()


def _overlapping(obstacles: np.ndarray) -> bool:
    b = as_boxes(obstacles)
    for i in range(len(b)):
        for j in range(i):
            if b[i, 0] < b[j, 2] and b[j, 0] < b[i, 2] and b[i, 1] < b[j, 3] and b[j, 1] < b[i, 3]:
                return True
    return False


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 15))
def test_sampled_scenario_is_valid(seed, n):
    world = WorldConfig(n_obstacles=n)
    s = sample_scenario(np.random.default_rng(seed), world)
    assert isinstance(s, Scenario)
    assert s.obstacles.shape == (n, 5)
    o = s.obstacles
    assert np.all(o[:, 2:4] >= 20.0) and np.all(o[:, 2:4] <= 150.0)
    assert np.all(o[:, 4] >= 20.0) and np.all(o[:, 4] <= 160.0)
    assert np.all(o[:, 0:2] >= 0.0) and np.all(o[:, 0:2] + o[:, 2:4] <= 1000.0)
    assert not _overlapping(o)
    boxes = as_boxes(o)
    for p in (s.start, s.target, s.charging_station):
        assert p.shape == (3,)
        assert np.all(p >= [0, 0, 0]) and np.all(p <= [1000, 1000, 160])
        assert not ref_inside(boxes, p)
    assert np.linalg.norm(s.start - s.target) > 10.0
    assert s.battery is None
    # the sampled scenario round-trips through the validator
    spec = {
        "start": s.start.tolist(),
        "target": s.target.tolist(),
        "charging_station": s.charging_station.tolist(),
        "obstacles": s.obstacles.tolist(),
        "battery": 1.0,
    }
    parsed = parse_scenario(spec, world)
    np.testing.assert_array_equal(parsed.obstacles, s.obstacles)


def test_sampling_is_deterministic_per_seed():
    a = sample_scenario(np.random.default_rng(7), WorldConfig(n_obstacles=10))
    b = sample_scenario(np.random.default_rng(7), WorldConfig(n_obstacles=10))
    c = sample_scenario(np.random.default_rng(8), WorldConfig(n_obstacles=10))
    np.testing.assert_array_equal(a.obstacles, b.obstacles)
    np.testing.assert_array_equal(a.start, b.start)
    assert not np.array_equal(a.obstacles, c.obstacles)


def test_sampled_worlds_are_the_ones_sampled_before():
    # A digest of 100 worlds as sample_scenario drew them before its sampling got cheaper: the same draws, the
    # same worlds (training and evaluation seeds name worlds, so they must not change).
    import hashlib

    h = hashlib.sha256()
    for n in (0, 5, 10, 40):
        for k in range(25):
            s = sample_scenario(np.random.default_rng(k), WorldConfig(n_obstacles=n))
            for a in (s.obstacles, s.start, s.target, s.charging_station):
                h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    assert h.hexdigest() == "7673ffd20549205aaa703bc6f8b8cc7b707d47da6b52ada018d467b2f98eafec"


def test_n_obstacles_override_and_dense_worlds():
    s = sample_scenario(np.random.default_rng(0), WORLD, n_obstacles=3)
    assert s.obstacles.shape == (3, 5)
    o = sample_obstacles(np.random.default_rng(1), WorldConfig(n_obstacles=300), 300)
    assert o.shape == (300, 5)
    assert not _overlapping(o)
    # the fill limit: 750 boxes of 20 m x 20 m fit in a 1000 m world
    small = WorldConfig(n_obstacles=750, obstacle_size_max_m=20.0)
    o = sample_obstacles(np.random.default_rng(1), small, 750)
    assert o.shape == (750, 5)
    assert not _overlapping(o[:150])


def test_every_admitted_obstacle_count_can_be_placed():
    try:
        env = make_env(n_obstacles=500)
    except ValueError:
        return  # rejected at build: fine
    env.reset(seed=0)
    assert len(env.sim.scenario(0).obstacles) == 500


def test_sampled_world_config_ranges():
    world = WorldConfig(
        size_m=400.0, h_min_m=10.0, h_max_m=60.0, n_obstacles=8, obstacle_size_min_m=5.0, obstacle_size_max_m=30.0
    )
    for seed in range(20):
        s = sample_scenario(np.random.default_rng(seed), world)
        assert np.all(s.obstacles[:, 2:4] <= 30.0) and np.all(s.obstacles[:, 2:4] >= 5.0)
        for p in (s.start, s.target, s.charging_station):
            assert 10.0 <= p[2] <= 60.0 and 0 <= p[0] <= 400 and 0 <= p[1] <= 400


def test_scenario_boxes_property():
    s = Scenario(
        obstacles=np.array([[1.0, 2.0, 3.0, 4.0, 5.0]]),
        start=np.zeros(3),
        target=np.ones(3),
        charging_stations=np.ones(3),
    )
    np.testing.assert_array_equal(s.boxes, [[1.0, 2.0, 4.0, 6.0, 5.0]])


# ------------------------------------------------------------ parse_scenario


def test_parse_valid_scenario():
    s = parse_scenario(scenario(obstacles=[[10, 20, 30, 40, 50]], battery=1), WORLD)
    np.testing.assert_array_equal(s.start, [500.0, 500.0, 80.0])
    np.testing.assert_array_equal(s.obstacles, [[10, 20, 30, 40, 50]])
    assert s.battery == 1.0 and isinstance(s.battery, float)
    # numpy inputs are fine
    s = parse_scenario(
        scenario(start=np.array([1.0, 2.0, 3.0]), obstacles=np.zeros((0, 5)), battery=np.float32(0.5)), WORLD
    )
    assert s.obstacles.shape == (0, 5)


def test_empty_obstacle_list_means_no_obstacles():
    s = parse_scenario(scenario(obstacles=[]), WORLD)
    assert s.obstacles.shape == (0, 5)


def test_points_on_a_roof_and_on_the_airspace_boundary_are_valid():
    s = parse_scenario(
        scenario(obstacles=[[400, 400, 200, 200, 80]], start=[500, 500, 80], target=[1000, 0, 160]), WORLD
    )
    assert s.start[2] == 80.0


BAD_SCENARIOS = [
    # (override, field named in the message)
    ({"start": [500, 500, 50], "obstacles": [[400, 400, 200, 200, 80]]}, "scenario.start"),
    ({"target": [450, 450, 0], "obstacles": [[400, 400, 200, 200, 80]]}, "scenario.target"),
    ({"charging_station": [400, 400, 10], "obstacles": [[400, 400, 200, 200, 80]]}, "scenario.charging_station"),
    ({"start": [-1, 500, 50]}, "scenario.start"),
    ({"start": [500, 1000.5, 50]}, "scenario.start"),
    ({"target": [500, 500, 161]}, "scenario.target"),
    ({"charging_station": [500, 500, -0.1]}, "scenario.charging_station"),
    ({"start": [500, 500]}, "scenario.start"),
    ({"start": [500, 500, 50, 1]}, "scenario.start"),
    ({"start": "here"}, "scenario.start"),
    ({"start": None}, "scenario.start"),
    ({"start": [500, float("nan"), 50]}, "scenario.start"),
    ({"start": [500, float("inf"), 50]}, "scenario.start"),
    ({"target": {"x": 1}}, "scenario.target"),
    ({"obstacles": [[10, 10, -5, 10, 10]]}, "scenario.obstacles[0]"),
    ({"obstacles": [[10, 10, 5, 0, 10]]}, "scenario.obstacles[0]"),
    ({"obstacles": [[10, 10, 5, 5, 10], [10, 10, 5, 5, -1]]}, "scenario.obstacles[1]"),
    ({"obstacles": [[-1, 10, 5, 5, 10]]}, "scenario.obstacles[0]"),
    ({"obstacles": [[990, 10, 20, 5, 10]]}, "scenario.obstacles[0]"),
    ({"obstacles": [[10, 10, 5, 5]]}, "scenario.obstacles[0]"),
    ({"obstacles": [[10, 10, 5, 5, "tall"]]}, "scenario.obstacles[0]"),
    ({"obstacles": [None]}, "scenario.obstacles[0]"),
    ({"obstacles": "none"}, "scenario.obstacles"),
    ({"obstacles": None}, "scenario.obstacles"),
    ({"obstacles": 3}, "scenario.obstacles"),
    ({"obstacles": {"a": 1}}, "scenario.obstacles"),
    ({"battery": 1.5}, "scenario.battery"),
    ({"battery": -0.1}, "scenario.battery"),
    ({"battery": float("nan")}, "scenario.battery"),
    ({"battery": True}, "scenario.battery"),
    ({"battery": "full"}, "scenario.battery"),
    ({"battery": None}, "scenario.battery"),
    ({"battery": [0.5]}, "scenario.battery"),
    ({"bogus": 1}, "scenario.bogus"),
]


@pytest.mark.parametrize(("override", "field"), BAD_SCENARIOS)
def test_bad_scenario_raises_value_error_naming_the_field(override, field):
    with pytest.raises(ValueError) as exc:
        parse_scenario(scenario(**override), WORLD)
    assert field in str(exc.value)


@pytest.mark.parametrize("key", SCENARIO_KEYS)
def test_missing_key(key):
    spec = scenario()
    del spec[key]
    with pytest.raises(ValueError, match=rf"scenario\.{key}"):
        parse_scenario(spec, WORLD)


@pytest.mark.parametrize("spec", [None, [], "start", 3, [("start", [1, 2, 3])]])
def test_scenario_must_be_a_mapping(spec):
    with pytest.raises(ValueError, match="scenario"):
        parse_scenario(spec, WORLD)


def test_airspace_of_the_config_is_used():
    world = WorldConfig(size_m=200.0, h_min_m=10.0, h_max_m=50.0, obstacle_size_max_m=100.0)
    with pytest.raises(ValueError, match=r"scenario\.start"):
        parse_scenario(scenario(start=[100, 100, 5], target=[150, 150, 20], charging_station=[10, 10, 20]), world)
    with pytest.raises(ValueError, match=r"scenario\.target"):
        parse_scenario(scenario(start=[100, 100, 20], target=[250, 150, 20], charging_station=[10, 10, 20]), world)
    with pytest.raises(ValueError, match=r"scenario.obstacles\[0\]"):
        parse_scenario(
            scenario(
                start=[100, 100, 20],
                target=[150, 150, 20],
                charging_station=[10, 10, 20],
                obstacles=[[150, 0, 60, 5, 5]],
            ),
            world,
        )


def test_env_reset_rejects_bad_scenarios_and_stays_usable():
    env = make_env()
    with pytest.raises(ValueError, match=r"scenario\.start"):
        env.reset(options={"scenario": scenario(start=[2000, 0, 0])})
    with pytest.raises(ValueError, match="bogus"):
        env.reset(options={"bogus": 1})
    obs, info = env.reset(options={"scenario": scenario()})
    assert info["position"] == [500.0, 500.0, 80.0]
    assert env.observation_space.contains(obs)


# Known bugs: non-ValueError exceptions escape parse_scenario.


def test_zero_dimensional_obstacles_array_is_a_value_error():
    with pytest.raises(ValueError, match=r"scenario\.obstacles"):
        parse_scenario(scenario(obstacles=np.array(5.0)), WORLD)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"start": [10**400, 0, 0]}, "scenario.start"),
        ({"obstacles": [[10**400, 0, 1, 1, 1]]}, "scenario.obstacles[0]"),
        ({"battery": 10**400}, "scenario.battery"),
    ],
)
def test_huge_integers_are_value_errors(override, field):
    with pytest.raises(ValueError) as exc:
        parse_scenario(scenario(**override), WORLD)
    assert field in str(exc.value)


# ------------------------------------------------------ garbage in, ValueError out

_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**60), 2**60),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-50.0, 1100.0),
    st.text(max_size=4),
    st.binary(max_size=4),
    st.complex_numbers(max_magnitude=1e3, allow_nan=False),
)
_values = st.recursive(
    _scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=6),
        st.tuples(children, children, children),
        st.dictionaries(st.text(max_size=3), children, max_size=3),
        st.lists(st.floats(-50.0, 1100.0), min_size=1, max_size=6).map(np.array),
    ),
    max_leaves=12,
)
_points = st.one_of(
    _values,
    st.lists(st.one_of(st.floats(-50.0, 1100.0), _scalars), min_size=3, max_size=3),
)
_obstacle_lists = st.one_of(
    _values,
    st.lists(st.lists(st.one_of(st.floats(-50.0, 1100.0), _scalars), min_size=5, max_size=5), max_size=4),
    st.lists(st.floats(-50.0, 1100.0), min_size=5, max_size=5).map(lambda r: [r]),
)
_fields = {
    "start": _points,
    "target": _points,
    "charging_station": _points,
    "obstacles": _obstacle_lists,
    "battery": st.one_of(_values, st.floats(-1.0, 2.0)),
}


@st.composite
def _garbage_scenarios(draw):
    base = scenario()
    spec = {}
    for key in SCENARIO_KEYS:
        choice = draw(st.sampled_from(["keep", "garbage", "drop"]))
        if choice == "keep":
            spec[key] = base[key]
        elif choice == "garbage":
            spec[key] = draw(_fields[key])
    if draw(st.booleans()):
        spec[draw(st.one_of(st.text(max_size=5), st.integers(), st.none()))] = draw(_values)
    return spec


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_garbage_scenarios(), _values))
def test_garbage_scenarios_raise_only_value_error(spec):
    try:
        s = parse_scenario(spec, WORLD)
    except ValueError:
        return
    # whatever was accepted is a valid world
    assert set(spec) == set(SCENARIO_KEYS)
    boxes = as_boxes(s.obstacles)
    for p in (s.start, s.target, s.charging_station):
        assert p.shape == (3,) and np.all(np.isfinite(p))
        assert np.all(p >= 0) and np.all(p <= [1000, 1000, 160])
        assert not ref_inside(boxes, p)
    assert 0.0 <= s.battery <= 1.0 and math.isfinite(s.battery)
    assert np.all(s.obstacles[:, 2:] > 0)


@settings(max_examples=60, deadline=None)
@given(_garbage_scenarios())
def test_garbage_through_env_reset_raises_only_value_error(spec):
    env = _ENV
    try:
        obs, _ = env.reset(options={"scenario": spec})
    except ValueError:
        return
    assert env.observation_space.contains(obs)


def test_the_dense30_family_is_thirty_separate_boxes_of_the_papers_generator():
    import gymnasium as gym

    from uavexp.sim.presets import load

    world = WorldConfig(**load("world", "dense30"))
    assert world.n_obstacles == 30 and world == WorldConfig(n_obstacles=30)  # the paper's generator otherwise
    for seed in range(20):
        s = sample_scenario(np.random.default_rng(seed), world)
        o = s.obstacles
        assert o.shape == (30, 5) and (o[:, 2:4] <= 100.0 + 1e-9).all() and (o[:, 2:4] >= 20.0).all()
        x0, y0, x1, y1 = o[:, 0], o[:, 1], o[:, 0] + o[:, 2], o[:, 1] + o[:, 3]
        overlap = (
            (x0[:, None] < x1[None]) & (x0[None] < x1[:, None]) & (y0[:, None] < y1[None]) & (y0[None] < y1[:, None])
        )
        assert not (overlap & ~np.eye(30, dtype=bool)).any()
    env = gym.make("uavexp/UAVNav-v0", world="dense30")
    env.reset(seed=3)
    assert env.unwrapped.sim.scenario(0).obstacles.shape == (30, 5)
    env.close()
