"""The batched vector env equals B single envs, step by step, including auto-resets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import ENV_ID, INFO_TYPES, SMALL_WORLD, scenario
from gymnasium.vector import AutoresetMode

from uavexp.envs.vector_env import UAVNavVectorEnv

SMALL = SMALL_WORLD
CONFIGS = {"default-short": {"n_obstacles": 10, "max_steps": 50}, "small": {**SMALL, "n_obstacles": 8}}


def _make_vec(num_envs, **kwargs):
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)


def _assert_info_row(infos, i, info):
    for key in INFO_TYPES:
        got = infos[key][i]
        if key in ("position", "wind"):
            assert got.tolist() == info[key], key
        else:
            assert got == info[key], (key, got, info[key])
            if key in ("battery", "energy_used_j", "distance_m"):
                assert float(got) == info[key]


def _assert_info_keys(infos, num_envs):
    data = {k for k in infos if not k.startswith("_")}
    assert data == set(INFO_TYPES)
    for key in INFO_TYPES:
        assert len(infos[key]) == num_envs
        assert infos[f"_{key}"].all()


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_next_step_autoreset_equals_single_envs(name):
    kwargs = CONFIGS[name]
    n, seed, steps = 6, 100, 300
    venv = _make_vec(n, **kwargs)
    assert isinstance(venv.unwrapped, UAVNavVectorEnv)
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    obs, infos = venv.reset(seed=seed)
    _assert_info_keys(infos, n)
    for i, env in enumerate(singles):
        o, info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        _assert_info_row(infos, i, info)
    rng = np.random.default_rng(7)
    pending = np.zeros(n, dtype=bool)
    ends = 0
    outcomes = set()
    for _ in range(steps):
        actions = rng.integers(0, 7, n)
        obs, rewards, term, trunc, infos = venv.step(actions)
        assert venv.observation_space.contains(obs)
        assert obs.shape == (n, venv.single_observation_space.shape[0])
        _assert_info_keys(infos, n)
        for i, env in enumerate(singles):
            if pending[i]:
                o, info = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = env.step(int(actions[i]))
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == pytest.approx(r, rel=1e-12, abs=1e-12)  # bit-exact: test_paper_rewards_are_bit_exact
            assert bool(term[i]) == te and bool(trunc[i]) == tr
            _assert_info_row(infos, i, info)
            if te or tr:
                ends += 1
                outcomes.add(info["outcome"])
        pending = term | trunc
    assert ends >= 2 * n
    assert len(outcomes) >= 2


def _reward_mismatches(n, steps, **kwargs):
    venv = _make_vec(n, **kwargs)
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    venv.reset(seed=0)
    for i, env in enumerate(singles):
        env.reset(seed=i)
    rng = np.random.default_rng(0)
    pending = np.zeros(n, dtype=bool)
    mismatches = []
    for _ in range(steps):
        actions = rng.integers(0, 7, n)
        _, rewards, term, trunc, _ = venv.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:
                env.reset()
                continue
            _, r, *_ = env.step(int(actions[i]))
            if rewards[i] != r:
                mismatches.append((float(rewards[i]), r))
        pending = term | trunc
    return mismatches


def test_shaped_rewards_are_bit_exact():
    assert _reward_mismatches(6, 100, reward="shaped", **CONFIGS["small"]) == []


def test_paper_rewards_are_bit_exact():
    assert _reward_mismatches(6, 100, reward="paper", **CONFIGS["small"]) == []


def test_same_step_autoreset_gives_final_obs_and_info():
    kwargs = CONFIGS["small"]
    n, seed = 5, 3
    venv = _make_vec(n, autoreset_mode="SameStep", **kwargs)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=seed + i)[0])
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(200):
        actions = rng.integers(0, 7, n)
        obs, rewards, term, trunc, infos = venv.step(actions)
        done = term | trunc
        if done.any():
            np.testing.assert_array_equal(infos["_final_obs"], done)
            np.testing.assert_array_equal(infos["_final_info"], done)
        else:
            assert "final_obs" not in infos
        for i, env in enumerate(singles):
            o, r, te, tr, info = env.step(int(actions[i]))
            assert rewards[i] == pytest.approx(r, rel=1e-12, abs=1e-12)
            assert bool(term[i]) == te and bool(trunc[i]) == tr
            if te or tr:
                ends += 1
                np.testing.assert_array_equal(infos["final_obs"][i], o)
                _assert_info_row(infos["final_info"], i, info)
                assert infos["final_info"]["outcome"][i] in ("success", "collision", "low_battery", "stuck")
                o, info = env.reset()
            else:
                if done.any():
                    assert infos["final_obs"][i] is None
            np.testing.assert_array_equal(obs[i], o)
            _assert_info_row(infos, i, info)
    assert ends >= n


def test_autoreset_mode_options():
    assert _make_vec(2).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert (
        UAVNavVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP).metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    )
    assert UAVNavVectorEnv(2, autoreset_mode="NextStep").metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    with pytest.raises(ValueError, match="Disabled"):
        UAVNavVectorEnv(2, autoreset_mode="Disabled")
    with pytest.raises(ValueError):
        UAVNavVectorEnv(2, autoreset_mode="bogus")


def test_config_keywords_reach_the_vector_env():
    venv = _make_vec(3, n_obstacles=2, observation="paper")
    assert venv.single_observation_space.shape == (22,)
    assert venv.observation_space.shape == (3, 22)
    assert venv.action_space.shape == (3,)
    venv.reset(seed=0)
    assert all(len(venv.unwrapped.sim.scenario(i).obstacles) == 2 for i in range(3))
    with pytest.raises(ValueError, match="bogus"):
        _make_vec(2, bogus=1)


def test_seed_list_and_scenario_options():
    venv = UAVNavVectorEnv(3)
    obs, _ = venv.reset(seed=[5, 9, 1])
    for i, s in enumerate([5, 9, 1]):
        np.testing.assert_array_equal(obs[i], gym.make(ENV_ID).reset(seed=s)[0])
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2])
    obs, infos = venv.reset(options={"scenario": scenario()})
    assert all(p.tolist() == [500.0, 500.0, 80.0] for p in infos["position"])
    assert np.all(obs == obs[0])
    specs = [scenario(start=[10.0 * (k + 1), 500.0, 80.0]) for k in range(2)] + [None]
    obs, infos = venv.reset(seed=0, options={"scenarios": specs})
    assert infos["position"][0].tolist() == [10.0, 500.0, 80.0]
    assert infos["position"][1].tolist() == [20.0, 500.0, 80.0]
    np.testing.assert_array_equal(obs[2], gym.make(ENV_ID).reset(seed=2)[0])
    with pytest.raises(ValueError, match="scenarios"):
        venv.reset(options={"scenarios": [scenario()]})
    with pytest.raises(ValueError, match=r"scenario\.battery"):
        venv.reset(options={"scenario": scenario(battery=2.0)})
    with pytest.raises(ValueError, match="bogus"):
        venv.reset(options={"bogus": 1})


def test_reset_mask_resets_only_some_worlds():
    venv = UAVNavVectorEnv(3)
    venv.reset(seed=0)
    venv.step(np.array([2, 2, 2]))
    before = venv.sim.pos.copy()
    obs, infos = venv.reset(options={"reset_mask": [False, True, False], "scenario": scenario()})
    np.testing.assert_array_equal(venv.sim.pos[[0, 2]], before[[0, 2]])
    assert infos["position"][1].tolist() == [500.0, 500.0, 80.0]
    assert infos["distance_m"][0] == 10.0 and infos["distance_m"][1] == 0.0
    np.testing.assert_array_equal(obs, venv.sim.observe())


def test_vector_env_rejects_bad_actions():
    venv = UAVNavVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError):
        venv.step(np.array([0, 9]))
    with pytest.raises(ValueError):
        venv.step(np.array([0, 1, 2]))


def test_reseeding_mid_episode_repeats_the_first_observation():
    venv = UAVNavVectorEnv(4, n_obstacles=6)
    first, _ = venv.reset(seed=21)
    for _ in range(5):
        venv.step(np.full(4, 2))
    again, infos = venv.reset(seed=21)
    np.testing.assert_array_equal(first, again)
    assert (infos["distance_m"] == 0.0).all() and (infos["energy_used_j"] == 0.0).all()
    other, _ = venv.reset(seed=22)
    np.testing.assert_array_equal(other[:3], first[1:])  # world i of seed 22 is world i + 1 of seed 21
