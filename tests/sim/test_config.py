"""Config dataclasses and make_config: every value is validated when an env is built."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from conftest import ENV_ID

from uavexp.sim.config import (
    EnergyConfig,
    RewardConfig,
    SelectorConfig,
    SimConfig,
    WorldConfig,
    make_config,
)
from uavexp.sim.core import BatchSim

# (flat keyword, group, bad values): at least one bad value for every leaf field.
BAD_VALUES = [
    ("size_m", "world", [-1.0, 0.0, "big", float("nan"), float("inf"), None, True]),
    ("h_min_m", "world", [-1.0, "low", float("nan")]),
    ("h_max_m", "world", [-5.0, 0.0, "high"]),
    ("n_obstacles", "world", [-1, 2.5, "5", True, None]),
    ("obstacle_size_min_m", "world", [-5.0, 0.0, "x"]),
    ("obstacle_size_max_m", "world", [-5.0, 0.0, "x"]),
    ("obstacle_height_min_m", "world", [-1.0, 0.0, [20]]),
    ("obstacle_height_max_m", "world", [-1.0, 0.0]),
    ("goal_radius_m", "world", [0.0, -10.0, "10"]),
    ("speed_mps", "world", [0.0, -10.0, float("inf")]),
    ("dt_s", "world", [0.0, -1.0]),
    ("n_rays", "world", [0, -16, 16.0, "16"]),
    ("r_fov_m", "world", [0.0, -100.0]),
    ("max_steps", "world", [0, -5, 10.5, "100"]),
    ("observation", "world", ["bogus", None, 3]),
    ("near_field_m", "world", [0, -10.0, float("inf"), "100"]),
    ("memory_steps", "world", [0, -1, 2.5, "32"]),
    ("mask_margin_m", "world", [-1.0, float("inf"), "5"]),
    ("mask_margin_moving_only", "world", ["no", 1, None]),
    ("layout", "world", ["manhattan", None, 1]),
    ("block_size_m", "world", [0.0, -10.0, "big"]),
    ("street_min_m", "world", [0.0, -5.0, "narrow"]),
    ("street_max_m", "world", [0.0, 10.0, "wide"]),
    ("tall_share", "world", [-0.1, 1.5, "half", float("nan")]),
    ("moving_share", "world", [-0.1, 1.01, None]),
    ("obstacle_speed_min_mps", "world", [-1.0, "slow", 6.0]),
    ("obstacle_speed_max_mps", "world", [-1.0, 0.5, float("inf")]),
    ("wind_speed_min_mps", "world", [-1.0, 3.0, "calm"]),
    ("wind_speed_max_mps", "world", [-1.0, "gale", float("nan")]),
    ("wind_gust_std_mps", "world", [-0.5, "gusty", float("inf")]),
    ("wind_gust_time_s", "world", [0.0, -5.0, "long", float("nan")]),
    ("n_charging_stations", "world", [0, -1, 2.5, "3"]),
    ("battery_preset", "energy", ["nope", None, 1]),
    ("capacity_mah", "energy", [-4000.0, 0.0, "4000"]),
    ("voltage_v", "energy", [-1.0, 0.0, "12V"]),
    ("p0_w", "energy", [-1.0, 0.0]),
    ("pi_w", "energy", [-1.0, 0.0]),
    ("u_tip_mps", "energy", [-1.0, 0.0]),
    ("v0_mps", "energy", [-1.0, 0.0]),
    ("d0", "energy", [-1.0, 0.0]),
    ("rho_kgpm3", "energy", [-1.0, 0.0]),
    ("solidity", "energy", [-1.0, 0.0]),
    ("rotor_area_m2", "energy", [-1.0, 0.0]),
    ("climb_power", "energy", ["yes", 1, None]),
    ("weight_n", "energy", [-20.0, 0.0]),
    ("charge_power_w", "energy", [-1.0, 0.0, "fast"]),
    ("terms", "reward", [{"bogus": 1.0}, {"distance": "a lot"}, {"success": float("nan")}, ["distance"], 3]),
    ("progress_gamma", "reward", [0.0, 1.5, -0.5, "0.99"]),
    ("goal_distance", "reward", ["manhattan", "", None, 3]),
    ("delta", "selector", [-0.5, "half", float("nan")]),
    ("metric", "selector", ["chebyshev", None]),
    ("latch", "selector", ["no", 0, None]),
    ("margin", "selector", [-0.1, "ten", float("inf")]),
    ("wind_aware", "selector", ["no", 1, None]),
    ("replan", "selector", ["no", 1, None]),
]


def test_bad_value_table_covers_every_field():
    groups = {"world": WorldConfig, "energy": EnergyConfig, "reward": RewardConfig, "selector": SelectorConfig}
    fields = {(f.name, g) for g, cls in groups.items() for f in dataclasses.fields(cls)}
    assert {(name, group) for name, group, _ in BAD_VALUES} == fields


@pytest.mark.parametrize(
    ("name", "group", "value"), [(n, g, v) for n, g, vs in BAD_VALUES for v in vs], ids=lambda x: repr(x)[:20]
)
def test_bad_value_raises_at_env_build_naming_the_key(name, group, value):
    with pytest.raises(ValueError) as exc:
        gym.make(ENV_ID, **{name: value})
    msg = str(exc.value)
    assert name in msg or (name == "terms" and "reward.terms" in msg), msg
    # the same check through a group mapping
    with pytest.raises(ValueError) as exc:
        make_config(**{group: {name: value}})
    assert name in str(exc.value)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"obstacle_size_min_m": 50.0, "obstacle_size_max_m": 40.0}, "obstacle_size_max_m"),
        ({"obstacle_height_min_m": 100.0, "obstacle_height_max_m": 50.0}, "obstacle_height_max_m"),
        ({"h_min_m": 100.0, "h_max_m": 100.0}, "h_max_m"),
        ({"size_m": 100.0, "obstacle_size_max_m": 150.0}, "obstacle_size_max_m"),
        ({"n_obstacles": 10000}, "n_obstacles"),
        ({"n_obstacles": 751}, "n_obstacles"),
        ({"layout": "grid", "block_size_m": 950.0}, "block_size_m"),
        ({"street_min_m": 50.0, "street_max_m": 40.0}, "street_max_m"),
        ({"wind_speed_min_mps": 5.0, "wind_speed_max_mps": 4.0}, "wind_speed_max_mps"),
    ],
)
def test_inconsistent_values_raise(kwargs, named):
    with pytest.raises(ValueError, match=named):
        gym.make(ENV_ID, **kwargs)


def test_a_replanning_selector_other_than_the_planner_names_the_key_and_the_metric():
    with pytest.raises(ValueError, match=r"invalid selector.replan=True: .*metric=planner only \(metric is reach\)"):
        make_config(selector={"metric": "reach", "replan": True})
    assert make_config(selector={"metric": "planner", "replan": True}).selector.replan


def test_a_wind_aware_selector_other_than_reach_names_the_key_and_the_metric():
    with pytest.raises(
        ValueError, match=r"invalid selector.wind_aware=True: .*metric=reach only \(metric is planner\)"
    ):
        make_config(selector={"metric": "planner", "wind_aware": True})
    assert make_config(selector={"metric": "reach", "wind_aware": True}).selector.wind_aware


def test_empty_size_range_message_says_so():
    with pytest.raises(ValueError, match="empty"):
        WorldConfig(obstacle_size_min_m=50.0, obstacle_size_max_m=40.0)
    WorldConfig(obstacle_size_min_m=50.0, obstacle_size_max_m=50.0)  # a single size is fine


def test_more_obstacles_than_fit_message():
    with pytest.raises(ValueError) as exc:
        gym.make(ENV_ID, n_obstacles=10000)
    assert "10000" in str(exc.value) and "fit" in str(exc.value)
    make_config(n_obstacles=750)  # at the limit


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"reward": {"bogus": 1}}, "bogus"),
        ({"reward": "nope"}, "nope"),
        ({"reward": 3}, "reward"),
        ({"battery_preset": "nope"}, "nope"),
        ({"bogus": 1}, "bogus"),
        ({"world": {"bogus": 1}}, "world.bogus"),
        ({"energy": {"size_m": 1000.0}}, "energy.size_m"),
        ({"world": "big"}, "world"),
        ({"selector": 1}, "selector"),
        ({"config": {"bogus": {}}}, "config.bogus"),
        ({"config": 42}, "config"),
    ],
)
def test_unknown_names_raise(kwargs, named):
    with pytest.raises(ValueError) as exc:
        gym.make(ENV_ID, **kwargs)
    assert named in str(exc.value)


def test_simconfig_checks_group_types():
    with pytest.raises(ValueError, match="world"):
        SimConfig(world={"n_obstacles": 3})
    with pytest.raises(ValueError, match="reward"):
        SimConfig(reward="paper")


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("r_fov_m", np.float32("nan")),
        ("speed_mps", np.float32("inf")),
        ("capacity_mah", np.float32("nan")),
        ("delta", np.float32("nan")),
        ("size_m", np.float32("inf")),
    ],
)
def test_non_finite_numpy_scalars_are_rejected(name, value):
    with pytest.raises(ValueError, match=name):
        make_config(**{name: value})


def test_non_finite_numpy_reward_weight_is_rejected():
    with pytest.raises(ValueError, match=r"reward\.terms\.success"):
        make_config(reward={"success": np.float64("nan")})


def test_non_finite_float32_reward_weight_is_rejected():
    with pytest.raises(ValueError, match=r"reward\.terms\.success"):
        make_config(reward={"success": np.float32("nan")})


# ------------------------------------------------------------------ valid input


def test_defaults_match_notes():
    cfg = make_config()
    w = cfg.world
    assert (w.size_m, w.h_min_m, w.h_max_m, w.n_obstacles) == (1000.0, 0.0, 160.0, 5)
    assert (w.obstacle_size_min_m, w.obstacle_size_max_m, w.obstacle_height_min_m, w.obstacle_height_max_m) == (
        20.0,
        150.0,
        20.0,
        160.0,
    )
    assert (w.goal_radius_m, w.speed_mps, w.dt_s, w.n_rays, w.r_fov_m) == (10.0, 10.0, 1.0, 16, 100.0)
    assert w.stride_m == 10.0
    # 3 world diagonals of flight: ceil(3 * sqrt(2 * 1000^2 + 160^2) / 10)
    assert w.episode_steps == 427
    assert WorldConfig(max_steps=50).episode_steps == 50
    assert cfg.energy.battery_preset == "paper" and cfg.energy.climb_power is False
    assert cfg.selector == SelectorConfig(delta=0.5, metric="euclidean", latch=True)
    assert cfg.reward.terms == {"distance": 1 / 40, "proximity": 1.0, "collision": 100.0}


def test_flat_keywords_route_to_their_group_and_override_groups():
    cfg = make_config(
        world=WorldConfig(n_obstacles=3, r_fov_m=50.0), n_obstacles=10, battery_preset="lipo4s", metric="manhattan"
    )
    assert cfg.world.n_obstacles == 10 and cfg.world.r_fov_m == 50.0
    assert cfg.energy.battery_preset == "lipo4s"
    assert cfg.selector.metric == "manhattan"


def test_config_object_and_mapping_inputs():
    base = SimConfig(world=WorldConfig(n_obstacles=2))
    assert make_config(base) is base or make_config(base) == base
    assert make_config(base, n_obstacles=4).world.n_obstacles == 4
    assert base.world.n_obstacles == 2  # not mutated
    nested = make_config({"world": {"n_obstacles": 7}, "reward": "shaped"})
    assert nested.world.n_obstacles == 7
    assert nested.reward.terms["success"] == 100.0
    assert make_config(**make_config(n_obstacles=9, reward="shaped_safe").to_dict()) == make_config(
        n_obstacles=9, reward="shaped_safe"
    )


def test_reward_inputs():
    assert make_config(reward="shaped").reward.terms == {
        "progress": 0.1,
        "success": 100.0,
        "collision": 100.0,
        "empty_battery": 100.0,
    }
    bare = make_config(reward={"success": 5, "step": 1}).reward
    assert bare.terms == {"success": 5.0, "step": 1.0}
    assert all(isinstance(v, float) for v in bare.terms.values())
    full = make_config(reward={"terms": {"success": 5}, "progress_gamma": 0.9}).reward
    assert full.progress_gamma == 0.9 and full.terms == {"success": 5.0}
    assert make_config(reward="shaped", progress_gamma=0.5).reward.progress_gamma == 0.5
    for name in ("paper", "shaped", "shaped_safe", "paper_bonus"):
        assert RewardConfig.preset(name).terms
    with pytest.raises(ValueError, match="nope"):
        RewardConfig.preset("nope")


def test_numpy_scalars_are_accepted():
    cfg = make_config(n_obstacles=np.int64(3), r_fov_m=np.float32(80.0), max_steps=np.int32(100))
    assert cfg.world.n_obstacles == 3 and cfg.world.r_fov_m == 80.0
    assert BatchSim(cfg, 1).max_steps == 100


def test_configs_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        WorldConfig().n_obstacles = 3  # type: ignore[misc]


@pytest.mark.parametrize("n", [0, 1.5, -2, True, "2"])
def test_batch_sim_rejects_bad_num_worlds(n):
    with pytest.raises(ValueError, match="num_worlds"):
        BatchSim(make_config(), n)
