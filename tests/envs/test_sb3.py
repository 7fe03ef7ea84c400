"""The Stable-Baselines3 VecEnv adapter: seeding, same-step auto-reset and its infos."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import ENV_ID, INFO_TYPES, SMALL_WORLD, check_info_contract, scenario
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from uavexp.envs.sb3 import UAVNavVecEnv

SMALL = {**SMALL_WORLD, "max_steps": 40, "n_obstacles": 8}


def test_is_an_sb3_vec_env_with_the_single_env_spaces():
    venv = UAVNavVecEnv(num_envs=4)
    assert isinstance(venv, VecEnv) and venv.num_envs == 4
    single = gym.make(ENV_ID)
    assert venv.observation_space == single.observation_space
    assert venv.action_space == single.action_space
    assert UAVNavVecEnv(num_envs=2, observation="paper").observation_space.shape == (22,)


def test_seed_then_reset_equals_single_envs():
    n, seed = 5, 11
    venv = UAVNavVecEnv(num_envs=n, n_obstacles=10)
    assert venv.seed(seed) == [seed + i for i in range(n)]
    obs = venv.reset()
    assert obs.shape == (n, 25) and obs.dtype == np.float32
    for i in range(n):
        np.testing.assert_array_equal(obs[i], gym.make(ENV_ID, n_obstacles=10).reset(seed=seed + i)[0])
    # seeding again repeats; resetting without a seed does not
    venv.seed(seed)
    np.testing.assert_array_equal(venv.reset(), obs)
    assert not np.array_equal(venv.reset(), obs)


def test_same_step_autoreset_equals_single_envs():
    n, seed = 4, 0
    kwargs = {**SMALL, "max_steps": 15}
    venv = UAVNavVecEnv(num_envs=n, **kwargs)
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    venv.seed(seed)
    obs = venv.reset()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=seed + i)[0])
    rng = np.random.default_rng(0)
    ends = truncations = 0
    for _ in range(200):
        actions = rng.integers(0, 7, n)
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.dtype == np.float32 and dones.dtype == bool and len(infos) == n
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(int(actions[i]))
            assert rewards[i] == pytest.approx(r, rel=1e-6)
            assert bool(dones[i]) == (te or tr)
            if te or tr:
                ends += 1
                truncations += tr
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (tr and not te)
                assert {k: infos[i][k] for k in INFO_TYPES} == info
                assert set(infos[i]) == {*INFO_TYPES, "terminal_observation", "TimeLimit.truncated"}
                o, info = env.reset()
            else:
                assert infos[i] == {}  # kept cheap unless full_info=True
            np.testing.assert_array_equal(obs[i], o)
    assert ends >= n and truncations >= 1


def test_full_info():
    venv = UAVNavVecEnv(num_envs=3, full_info=True)
    venv.seed(0)
    venv.reset()
    _, _, dones, infos = venv.step(np.full(3, 6))
    assert not dones.any()
    for info in infos:
        check_info_contract(info)
        assert info["outcome"] is None


def test_collision_reports_terminal_observation_and_not_truncated():
    venv = UAVNavVecEnv(num_envs=2)
    venv.set_options({"scenario": scenario(start=[95.0, 500.0, 20.0], obstacles=[[100.0, 0.0, 4.0, 1000.0, 50.0]])})
    obs = venv.reset()
    assert np.all(obs == obs[0])
    obs, rewards, dones, infos = venv.step(np.array([2, 6]))  # world 0 crashes into the wall
    assert dones.tolist() == [True, False]
    assert rewards[0] == -100.0
    assert infos[0]["outcome"] == "collision" and infos[0]["TimeLimit.truncated"] is False
    assert infos[0]["position"] == [105.0, 500.0, 20.0]
    assert infos[0]["terminal_observation"][8] * 100.0 == pytest.approx(1.0, abs=1e-4)  # the wall 1 m behind
    assert venv.sim.pos[0].tolist() != [105.0, 500.0, 20.0]  # reset to a fresh random world
    assert infos[1] == {}


def test_step_limit_sets_time_limit_truncated():
    venv = UAVNavVecEnv(num_envs=2, max_steps=3)
    venv.seed(1)
    venv.reset()
    for _ in range(2):
        assert not venv.step(np.full(2, 6))[2].any()
    _, _, dones, infos = venv.step(np.full(2, 6))
    assert dones.all()
    for info in infos:
        assert info["outcome"] == "stuck" and info["TimeLimit.truncated"] is True
    # the next episodes have started
    assert venv.sim.steps.tolist() == [0, 0]


def test_vec_env_attribute_interface_and_monitor():
    venv = UAVNavVecEnv(num_envs=3, max_steps=5)
    assert venv.get_attr("num_envs") == [3, 3, 3]
    assert venv.get_attr("num_envs", indices=1) == [3]
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 3
    assert venv.get_images() == [None] * 3
    venv.set_attr("full_info", True)
    assert venv.full_info is True
    monitored = VecMonitor(venv)
    monitored.seed(0)
    monitored.reset()
    for _ in range(5):
        _, _, dones, infos = monitored.step(np.full(3, 6))
    assert dones.all()
    assert all(info["episode"]["l"] == 5 for info in infos)
    monitored.close()


def test_options_are_cleared_after_reset():
    venv = UAVNavVecEnv(num_envs=2)
    venv.set_options({"scenario": scenario(start=[10.0, 500.0, 80.0])})
    venv.reset()
    assert venv.sim.pos[:, 0].tolist() == [10.0, 10.0]
    venv.reset()
    assert venv.sim.pos[:, 0].tolist() != [10.0, 10.0]  # random worlds again


def test_bad_scenario_option_is_a_value_error():
    venv = UAVNavVecEnv(num_envs=2)
    venv.set_options({"scenario": scenario(battery=5.0)})
    with pytest.raises(ValueError, match=r"scenario\.battery"):
        venv.reset()
    venv.set_options({"bogus": 1})
    with pytest.raises(ValueError, match="bogus"):
        venv.reset()


def test_per_world_options_are_applied_or_rejected():
    venv = UAVNavVecEnv(num_envs=2)
    venv.set_options(
        [{"scenario": scenario(start=[10.0, 500.0, 80.0])}, {"scenario": scenario(start=[20.0, 500.0, 80.0])}]
    )
    try:
        venv.reset()
    except ValueError:
        return  # refusing them loudly is acceptable too
    assert venv.sim.pos[:, 0].tolist() == [10.0, 20.0]
