"""The reward: eq. (10) literally for the 'paper' preset, and the composable terms."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import FORWARD, HOVER, LEFT, make_env, reset_to

from uavexp.sim.config import RewardConfig
from uavexp.sim.reward import RewardFunction, StepEvents


def _events(**kw):
    base = {
        "d_goal_before": np.array([410.0, 50.0]),
        "d_goal_after": np.array([400.0, 60.0]),
        "sensors_m": np.stack([np.full(16, 100.0), np.r_[np.full(8, 50.0), np.full(8, 100.0)]]),
        "r_fov_m": 100.0,
        "collided": np.array([False, False]),
        "success": np.array([False, False]),
        "low_battery": np.array([False, False]),
    }
    base.update(kw)
    return StepEvents(**base)


def _fn(terms, gamma=0.99):
    return RewardFunction(RewardConfig(terms=terms, progress_gamma=gamma))


def test_paper_preset_is_eq_10():
    r = RewardFunction(RewardConfig.preset("paper"))(_events())
    np.testing.assert_allclose(r, [-400 / 40, -60 / 40 + 8 * (50 - 100)])


def test_collision_replaces_the_flying_terms():
    ev = _events(collided=np.array([True, False]))
    r = RewardFunction(RewardConfig.preset("paper"))(ev)
    np.testing.assert_allclose(r, [-100.0, -60 / 40 - 400])
    assert float(_fn({"distance": 1.0})(ev)[0]) == 0.0  # no collision term: 0 on the crash step


def test_each_term():
    ev = _events(success=np.array([True, False]), low_battery=np.array([False, True]))
    np.testing.assert_allclose(_fn({"distance": 2.0})(ev), [-800.0, -120.0])
    np.testing.assert_allclose(_fn({"proximity": 0.5})(ev), [0.0, -200.0])
    np.testing.assert_allclose(_fn({"progress": 1.0}, gamma=0.9)(ev), [410 - 0.9 * 400, 50 - 0.9 * 60])
    np.testing.assert_allclose(_fn({"success": 7.0})(ev), [7.0, 0.0])
    np.testing.assert_allclose(_fn({"empty_battery": 3.0})(ev), [0.0, -3.0])
    np.testing.assert_allclose(_fn({"step": 0.25})(ev), [-0.25, -0.25])
    np.testing.assert_allclose(_fn({})(ev), [0.0, 0.0])
    # terms add up
    both = _fn({"success": 7.0, "step": 0.25, "distance": 2.0})(ev)
    np.testing.assert_allclose(both, [7.0 - 0.25 - 800.0, -0.25 - 120.0])


def test_success_and_step_apply_on_collision_steps_too():
    ev = _events(collided=np.array([True, True]), low_battery=np.array([True, False]))
    r = _fn({"collision": 50.0, "step": 1.0, "empty_battery": 10.0, "progress": 1.0})(ev)
    np.testing.assert_allclose(r, [-50.0 - 1.0 - 10.0, -50.0 - 1.0])


def test_needs_sensors():
    assert RewardFunction(RewardConfig.preset("paper")).needs_sensors
    assert not RewardFunction(RewardConfig.preset("shaped")).needs_sensors
    assert not _fn({"proximity": 0.0}).needs_sensors


# ------------------------------------------------------------ hand computation in the env

#: Box x in [520, 560], y in [400, 600], 100 m tall, between the UAV and the target.
BOX = [520.0, 400.0, 40.0, 200.0, 100.0]
HAND = {
    "start": [500.0, 500.0, 50.0],
    "target": [900.0, 500.0, 50.0],
    "charging_station": [100.0, 500.0, 50.0],
    "obstacles": [BOX],
    "battery": 0.5,
}


def _sensor_sum_at(x_gap: float) -> float:
    """Σ(s_i − 100) for a UAV ``x_gap`` metres in front of the box face, by hand.

    Rays at 0, ±22.5, ±45, ±67.5 degrees hit the face x = 520 at x_gap / cos(angle)
    (all within the face's y extent and 100 m); the other nine rays see nothing.
    """
    total = 0.0
    for a in (0.0, 22.5, -22.5, 45.0, -45.0, 67.5, -67.5):
        d = x_gap / math.cos(math.radians(a))
        assert d < 100 and abs(x_gap * math.tan(math.radians(a))) < 100
        total += d - 100.0
    return total


def test_paper_reward_by_hand():
    env = make_env(reward="paper")
    _, info = env.reset(options={"scenario": HAND})
    # LOS blocked: need = 400 * 1.5 + 400 = 1000 m < 1500 m of range -> target
    assert info["task"] == "target"
    obs, r, term, trunc, info = env.step(FORWARD)  # to x = 510
    assert not term and not trunc
    np.testing.assert_allclose(obs[:16] * 100.0, [
        10.0, 10 / math.cos(math.radians(22.5)), 10 / math.cos(math.radians(45)), 10 / math.cos(math.radians(67.5)),
        *[100.0] * 9,
        10 / math.cos(math.radians(67.5)), 10 / math.cos(math.radians(45)), 10 / math.cos(math.radians(22.5)),
    ], atol=1e-4)  # fmt: skip
    assert r == pytest.approx(-390.0 / 40.0 + _sensor_sum_at(10.0), abs=1e-6)
    # hovering: same state, same reward
    _, r2, *_ = env.step(HOVER)
    assert r2 == pytest.approx(r, abs=1e-9)
    # the next stride ends on the box face: collision, -R_C
    _, r3, term, _, info = env.step(FORWARD)
    assert term and info["outcome"] == "collision"
    assert r3 == -100.0


def test_paper_reward_uses_the_cs_distance_when_charging():
    env = make_env(reward="paper")
    _, info = env.reset(options={"scenario": {**HAND, "battery": 0.2}})  # 600 m < 1000 m -> charge
    assert info["task"] == "charge"
    _, r, *_ = env.step(LEFT)  # to (500, 510, 50): d_CS = sqrt(400^2 + 10^2)
    d_cs = math.hypot(400.0, 10.0)
    # the box is 20 m ahead in +x: rays 0, ±22.5, ±45, ±67.5 hit the face within y in [400, 600]
    expected_prox = 0.0
    for a in (0.0, 22.5, -22.5, 45.0, -45.0, 67.5, -67.5):
        d = 20.0 / math.cos(math.radians(a))
        if d <= 100.0:
            expected_prox += d - 100.0
    assert r == pytest.approx(-d_cs / 40.0 + expected_prox, abs=1e-4)


def test_default_reward_is_paper():
    a, b = make_env(), make_env(reward="paper")
    a.reset(options={"scenario": HAND})
    b.reset(options={"scenario": HAND})
    assert a.step(FORWARD)[1] == b.step(FORWARD)[1]


@pytest.mark.parametrize("gamma", [None, 0.99, 1.0])
def test_shaped_progress_by_hand(gamma):
    env = make_env(reward="shaped") if gamma is None else make_env(reward="shaped", progress_gamma=gamma)
    g = env.config.reward.progress_gamma  # the configured discount (default when None)
    env.reset(options={"scenario": HAND})
    _, r, *_ = env.step(FORWARD)  # d_t: 400 -> 390
    assert r == pytest.approx(0.1 * (400.0 - g * 390.0), abs=1e-9)
    _, r, *_ = env.step(HOVER)  # 390 -> 390
    assert r == pytest.approx(0.1 * (390.0 - g * 390.0), abs=1e-9)
    _, r, *_ = env.step(LEFT)  # moving sideways: d_t = hypot(390, 10)
    assert r == pytest.approx(0.1 * (390.0 - g * math.hypot(390.0, 10.0)), abs=1e-9)


def test_progress_gamma_and_weight():
    env = make_env(reward={"progress": 2.0}, progress_gamma=0.5)
    env.reset(options={"scenario": HAND})
    _, r, *_ = env.step(FORWARD)
    assert r == pytest.approx(2.0 * (400.0 - 0.5 * 390.0), abs=1e-9)


def test_success_bonus_by_hand():
    env = make_env(reward="shaped")
    g = env.config.reward.progress_gamma
    reset_to(env, start=[885.0, 900.0, 80.0], battery=1.0)  # 15 m before the target
    _, r, term, _, info = env.step(FORWARD)
    assert term and info["outcome"] == "success"
    assert r == pytest.approx(0.1 * (15.0 - g * 5.0) + 100.0, abs=1e-9)


def test_collision_penalty_in_shaped():
    env = make_env(reward="shaped")
    reset_to(env, start=[95.0, 500.0, 20.0], obstacles=[[100.0, 0.0, 4.0, 1000.0, 50.0]])
    _, r, term, _, info = env.step(FORWARD)
    assert term and info["outcome"] == "collision" and r == -100.0


def test_empty_battery_penalty_by_hand():
    env = make_env(reward="shaped", progress_gamma=0.9)
    g = 0.9
    _, info = reset_to(env, battery=0.0)
    assert info["task"] == "charge"  # an empty battery reaches nothing
    d_cs = math.dist([500.0, 500.0, 80.0], [100.0, 100.0, 80.0])
    _, r, term, _, info = env.step(HOVER)
    assert term and info["outcome"] == "low_battery"
    assert r == pytest.approx(0.1 * (d_cs - g * d_cs) - 100.0, abs=1e-9)


def test_step_cost_by_hand():
    env = make_env(reward={"step": 0.5})
    reset_to(env)
    for a in (HOVER, FORWARD, LEFT):
        assert env.step(a)[1] == -0.5


def test_shaped_safe_terms_by_hand():
    env = make_env(reward="shaped_safe")
    g = env.config.reward.progress_gamma
    env.reset(options={"scenario": HAND})
    _, r, *_ = env.step(FORWARD)
    expected = 0.1 * (400.0 - g * 390.0) + _sensor_sum_at(10.0) / 1600.0 - 0.01
    assert r == pytest.approx(expected, abs=1e-6)


def test_charge_term_pays_on_arrival_at_the_station_only_when_the_task_is_to_charge():
    fn = _fn({"charge": 50.0})
    ev = _events(charged=np.array([True, False]))
    assert fn(ev).tolist() == [50.0, 0.0]
    assert fn(_events()).tolist() == [0.0, 0.0]  # no charged events given: nothing


@pytest.mark.parametrize(("battery", "expected"), [(0.05, 50.0), (1.0, 0.0)])
def test_charge_term_in_the_env(battery, expected):
    # The station two strides ahead: with a low battery the task is to charge and the arrival pays;
    # with a full one the task is the target, and passing through the station pays nothing.
    scenario = {"start": [100, 100, 50], "target": [900, 900, 50], "charging_station": [125, 100, 50],
                "obstacles": [], "battery": battery}  # fmt: skip
    env = gym.make("uavexp/UAVNav-v0", reward={"charge": 50.0})
    env.reset(seed=0, options={"scenario": scenario})
    assert bool(env.unwrapped.sim.task_target[0]) is (expected == 0.0)
    assert env.step(FORWARD)[1] == 0.0
    _, r, *_ = env.step(FORWARD)
    assert r == expected
    _, r, *_ = env.step(HOVER)  # staying at the station is no new arrival
    assert r == 0.0
