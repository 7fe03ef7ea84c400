"""The algorithm registry is the one list: config validation, model creation and loading all read it."""

from __future__ import annotations

import pytest

from uavexp.agents import registry
from uavexp.agents.learned import load_model, make_model
from uavexp.agents.registry import AlgoSpec
from uavexp.config import AlgoConfig
from uavexp.envs.sb3 import UAVNavVecEnv


def test_every_registered_algorithm_has_a_preset_and_its_class():
    from uavexp.sim import presets

    for name, entry in registry.ALGOS.items():
        assert entry.name == name and entry.policies
        assert name in {presets.load("algo", p).get("name") for p in presets.names("algo")}
        assert registry.algo_class(name).__name__ == entry.class_name


def test_an_unknown_algorithm_names_the_registered_ones():
    with pytest.raises(ValueError, match=r"invalid algo.name='sac': valid values are ppo, a2c, dqn"):
        AlgoConfig(name="sac")


def test_an_algorithm_is_one_registry_entry(monkeypatch, tmp_path):
    """A new entry is checked, made, trained, saved and loaded with no other change."""
    monkeypatch.setitem(registry.ALGOS, "a2c_again", AlgoSpec("a2c_again", "stable_baselines3.a2c.a2c", "A2C"))
    with pytest.raises(ValueError, match=r"algo.kwargs.buffer_size.*not a A2C_AGAIN argument"):
        AlgoConfig(name="a2c_again", kwargs={"buffer_size": 10})
    with pytest.raises(ValueError, match=r"invalid algo.policy='CnnPolicy': valid values are MlpPolicy"):
        AlgoConfig(name="a2c_again", policy="CnnPolicy")
    cfg = AlgoConfig(name="a2c_again", kwargs={"n_steps": 4})
    model = make_model(cfg, UAVNavVecEnv(2), seed=0)
    model.learn(16)
    model.save(tmp_path / "m.zip")
    loaded = load_model(tmp_path / "m.zip", algo="a2c_again", inference=True)
    assert type(loaded).__name__ == "A2C" and loaded.n_steps == 4


def test_a_missing_library_is_named():
    entry = AlgoSpec("nope", "not_a_package.algo", "Algo", distribution="not-a-package")
    with pytest.raises(ValueError, match=r"invalid algo.name='nope': needs not-a-package; install it with"):
        entry.load_class()
