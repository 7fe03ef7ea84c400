"""The single-world Gymnasium env: API checks, seeding, config inputs and invariants over random play."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import (
    ENV_ID,
    GOAL_RADIUS_M,
    HOVER,
    OUTCOMES,
    P_HOVER_W,
    SMALL_WORLD,
    UNIT_MOVES,
    as_boxes,
    check_info_contract,
    make_env,
    ref_axis_segment_hits,
    ref_inside,
)
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from uavexp.envs.uav_env import UAVNavEnv
from uavexp.sim.config import SimConfig, WorldConfig
from uavexp.sim.energy import EnergyModel


@pytest.mark.parametrize("observation", ["default", "paper"])
def test_gymnasium_check_env(observation):
    env = gym.make(ENV_ID, observation=observation)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("observation", ["default", "paper"])
def test_sb3_check_env(observation):
    env = gym.make(ENV_ID, observation=observation)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []


def test_spaces():
    env = gym.make(ENV_ID)
    assert env.action_space == gym.spaces.Discrete(7)
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box) and space.dtype == np.float32 and space.shape == (25,)
    np.testing.assert_array_equal(space.low[:16], 0.0)
    np.testing.assert_array_equal(space.high[:16], 1.0)
    np.testing.assert_allclose(space.high[16:22], [1, 1, 0.16, 1, 1, 0.16], rtol=1e-6)
    np.testing.assert_allclose(space.low[16:22], [-1, -1, -0.16, -1, -1, -0.16], rtol=1e-6)
    np.testing.assert_array_equal(space.low[22:], 0.0)
    np.testing.assert_array_equal(space.high[22:], 1.0)
    assert gym.make(ENV_ID, observation="paper").observation_space.shape == (22,)
    assert gym.make(ENV_ID, n_rays=8).observation_space.shape == (17,)


def test_render_mode_is_checked():
    with pytest.raises(ValueError, match="render_mode"):
        UAVNavEnv(render_mode="human")
    assert UAVNavEnv().render() is None


def test_registered_and_constructible_by_id():
    assert ENV_ID in gym.registry
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, UAVNavEnv)


# ------------------------------------------------------------------ config objects


def test_accepts_a_sim_config():
    cfg = SimConfig(world=WorldConfig(n_obstacles=3, max_steps=77))
    env = gym.make(ENV_ID, config=cfg)
    assert env.unwrapped.config == cfg
    env.reset(seed=0)
    assert len(env.unwrapped.sim.scenario(0).obstacles) == 3
    assert env.unwrapped.sim.max_steps == 77


def test_accepts_a_world_config_and_reward_preset_and_flat_keywords():
    env = gym.make(ENV_ID, world=WorldConfig(n_obstacles=2), reward="shaped")
    assert env.unwrapped.config.world.n_obstacles == 2
    assert env.unwrapped.config.reward.terms["success"] == 100.0
    env = gym.make(ENV_ID, n_obstacles=10)
    env.reset(seed=0)
    assert len(env.unwrapped.sim.scenario(0).obstacles) == 10
    env = gym.make(ENV_ID, config=SimConfig(world=WorldConfig(n_obstacles=3)), n_obstacles=4)
    env.reset(seed=0)
    assert len(env.unwrapped.sim.scenario(0).obstacles) == 4
    env = gym.make(ENV_ID, config={"world": {"n_obstacles": 1}, "energy": {"battery_preset": "literal"}})
    assert env.unwrapped.sim.energy.capacity_j == pytest.approx(4000.0)


def test_config_changes_behaviour():
    a = gym.make(ENV_ID, reward="shaped")
    b = gym.make(ENV_ID)
    a.reset(seed=5)
    b.reset(seed=5)
    ra, rb = a.step(HOVER)[1], b.step(HOVER)[1]
    assert ra != rb


# ------------------------------------------------------------------ seeding


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [(obs.copy(), None, None, None, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, trunc, info))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs.copy(), None, None, None, info))
    return out


def test_same_seed_same_trajectory():
    actions = np.random.default_rng(0).integers(0, 7, 400)
    a = _rollout(gym.make(ENV_ID, n_obstacles=10, max_steps=80), 42, actions)
    b = _rollout(gym.make(ENV_ID, n_obstacles=10, max_steps=80), 42, actions)
    assert len(a) == len(b) > 400  # episodes ended and reset without a seed
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    c = _rollout(gym.make(ENV_ID, n_obstacles=10, max_steps=80), 43, actions)
    assert not np.array_equal(a[0][0], c[0][0])


def test_reseeding_the_same_env_repeats_itself():
    env = gym.make(ENV_ID)
    o1, i1 = env.reset(seed=9)
    env.step(2)
    env.reset()
    o2, i2 = env.reset(seed=9)
    np.testing.assert_array_equal(o1, o2)
    assert i1 == i2


def test_reset_without_seed_draws_new_worlds():
    env = gym.make(ENV_ID)
    env.reset(seed=1)
    s1 = env.unwrapped.sim.scenario(0)
    env.reset()
    s2 = env.unwrapped.sim.scenario(0)
    assert not np.array_equal(s1.obstacles, s2.obstacles)


def test_info_at_reset():
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=0)
    check_info_contract(info)
    assert info["outcome"] is None and info["energy_used_j"] == 0.0 and info["distance_m"] == 0.0
    assert info["charges"] == 0
    assert obs[22] == pytest.approx(info["battery"], rel=1e-6)
    assert obs[23] == (1.0 if info["task"] == "target" else 0.0)
    assert obs[24] == pytest.approx(info["position"][2] / 160.0, rel=1e-6)


# --------------------------------------------------------- property-based play

SMALL = SMALL_WORLD
CONFIGS = {
    "paper": {"max_steps": 120},
    "small": SMALL,
    "small-climb": {**SMALL, "climb_power": True, "metric": "manhattan", "observation": "paper"},
    "small-slow-charge": {**SMALL, "charge_power_w": 500.0, "latch": False},
}
_ENVS: dict[tuple[str, int], UAVNavEnv] = {}


def _env_for(name: str, n_obstacles: int) -> UAVNavEnv:
    key = (name, n_obstacles)
    if key not in _ENVS:
        _ENVS[key] = make_env(**CONFIGS[name], n_obstacles=n_obstacles)
    return _ENVS[key]


_action_runs = st.lists(st.tuples(st.integers(0, 6), st.integers(1, 12)), min_size=1, max_size=40)


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(sorted(CONFIGS)),
    seed=st.integers(0, 2**31 - 1),
    n_obstacles=st.integers(0, 15),
    runs=_action_runs,
)
def test_invariants_over_random_play(name, seed, n_obstacles, runs):
    env = _env_for(name, n_obstacles)
    cfg = env.config
    world = cfg.world
    model = EnergyModel.from_config(cfg.energy, world.speed_mps, world.dt_s)
    cap = model.capacity_j
    lo = np.array([0.0, 0.0, world.h_min_m])
    hi = np.array([world.size_m, world.size_m, world.h_max_m])
    actions = [a for a, k in runs for _ in range(k)]

    obs, info = env.reset(seed=seed)
    episodes = 0
    steps_in_episode = 0

    def start_episode(obs, info):
        assert env.observation_space.contains(obs)
        check_info_contract(info)
        assert info["outcome"] is None and info["distance_m"] == 0.0 and info["energy_used_j"] == 0.0
        assert info["charges"] == 0
        s = env.sim.scenario(0)
        assert len(s.obstacles) == n_obstacles
        boxes = as_boxes(s.obstacles)
        assert not ref_inside(boxes, info["position"])
        return boxes, s.charging_station.copy(), s.target.copy()

    boxes, cs, target = start_episode(obs, info)
    for a in actions:
        before = info
        p0 = np.array(before["position"])
        obs, reward, term, trunc, info = env.step(a)
        steps_in_episode += 1
        check_info_contract(info)
        assert env.observation_space.contains(obs), obs
        assert isinstance(reward, float) and math.isfinite(reward)
        assert isinstance(term, bool) and isinstance(trunc, bool)
        p1 = np.array(info["position"])

        # kinematics: one clipped stride
        expected = np.clip(p0 + world.stride_m * np.array(UNIT_MOVES[a]), lo, hi)
        np.testing.assert_allclose(p1, expected, atol=1e-9)
        assert np.all(p1 >= lo) and np.all(p1 <= hi)
        moved = float(np.abs(expected - p0).sum())
        assert info["distance_m"] - before["distance_m"] == pytest.approx(moved, abs=1e-9)
        if a != HOVER and moved == world.stride_m:
            assert info["distance_m"] - before["distance_m"] == pytest.approx(10.0)

        # energy: every move action drains P(V)dt (+ climb), hover P(0)dt
        drain = model.hover_energy_j if a == HOVER else model.move_energy_j
        if a == 0:
            drain += model.climb_extra_w * world.dt_s
        assert info["energy_used_j"] - before["energy_used_j"] == pytest.approx(drain, rel=1e-9)
        in_cs = float(np.linalg.norm(p1 - cs)) <= GOAL_RADIUS_M
        if info["battery"] > before["battery"] + 1e-12:
            assert in_cs, "battery rose away from the CS"
        if not in_cs:
            assert info["battery"] == pytest.approx(max(before["battery"] - drain / cap, 0.0), abs=1e-12)
        if in_cs and not term and cfg.energy.charge_power_w is None:
            assert info["battery"] == 1.0
        assert 0.0 <= info["battery"] <= 1.0

        # charges count arrivals into the CS range; the latch holds 'charge' until charging
        was_in_cs = float(np.linalg.norm(p0 - cs)) <= GOAL_RADIUS_M
        arrived = in_cs and not was_in_cs and not term
        assert info["charges"] - before["charges"] == int(arrived)
        if cfg.selector.latch and before["task"] == "charge" and info["task"] == "target":
            assert in_cs and not term, "charge -> target without charging"

        # collision iff the move's segment touches a box below its roof (exact for axis-aligned moves)
        collided = ref_axis_segment_hits(boxes, p0, p1)
        assert (info["outcome"] == "collision") == collided
        if ref_inside(boxes, p1):
            assert info["outcome"] == "collision", "inside an obstacle without a collision"

        # outcomes
        success = float(np.linalg.norm(p1 - target)) <= GOAL_RADIUS_M and not collided
        assert (info["outcome"] == "success") == success
        low = info["battery"] == 0.0 and not in_cs and not collided and not success
        assert (info["outcome"] == "low_battery") == low
        assert trunc == (info["outcome"] == "stuck")
        assert trunc == (steps_in_episode >= world.episode_steps and not term)
        assert term == (info["outcome"] in ("success", "collision", "low_battery"))
        assert not (term and trunc)
        assert (info["outcome"] is None) == (not term and not trunc)
        assert obs[16:19].tolist() == pytest.approx(((target - p1) / world.size_m).tolist(), abs=1e-6)
        if world.observation == "default":
            assert obs[22] == pytest.approx(info["battery"], abs=1e-6)
            assert obs[23] == (1.0 if info["task"] == "target" else 0.0)
        if term or trunc:
            assert info["outcome"] in OUTCOMES
            episodes += 1
            steps_in_episode = 0
            obs, info = env.reset()
            boxes, cs, target = start_episode(obs, info)


def test_invariant_configs_reach_every_outcome_and_the_cs():
    """The property test's configs do reach collisions, empty batteries, the CS and the step limit."""
    seen = set()
    charges = 0
    rng = np.random.default_rng(0)
    for name in ("small", "paper"):
        env = _env_for(name, 10)
        env.reset(seed=0)
        for _ in range(1500):
            a = int(rng.integers(0, 7)) if rng.random() < 0.3 else 2 + int(rng.integers(0, 4))
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                seen.add(info["outcome"])
                charges += info["charges"]
                env.reset()
    assert {"collision", "low_battery", "stuck"} <= seen
    assert charges > 0


def test_success_is_reachable_by_a_greedy_policy():
    env = _env_for("small", 0)
    outcomes = []
    for seed in range(5):
        env.reset(seed=seed)
        for _ in range(200):
            rel = env.sim.target[0] - env.sim.pos[0]
            k = int(np.argmax(np.abs(rel)))
            a = [2, 4, 0][k] if rel[k] > 0 else [3, 5, 1][k]
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                outcomes.append(info["outcome"])
                break
    assert "success" in outcomes


def test_hover_costs_hover_power_in_the_gym_wrapper():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    info = env.step(HOVER)[4]
    assert info["energy_used_j"] == pytest.approx(P_HOVER_W, rel=1e-9)
