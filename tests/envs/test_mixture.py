"""The training batch of several world families (``train.worlds``): each slot its family's world, seeded as alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavexp.envs.mixture import MixtureVecEnv, deal
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.sim.config import family_world, make_config


@pytest.mark.parametrize(
    ("n", "weights", "want"),
    [
        (64, {"a": 1, "b": 1, "c": 1, "d": 1, "e": 1, "f": 1, "g": 1, "h": 1}, [8] * 8),
        (10, {"a": 3, "b": 1}, [7, 3]),
        (3, {"a": 100, "b": 1, "c": 1}, [1, 1, 1]),  # at least one world each
        (7, {"a": 1, "b": 1}, [4, 3]),
    ],
)
def test_the_worlds_are_dealt_by_weight_and_every_family_gets_one(n, weights, want):
    assert deal(n, weights) == want


def test_too_few_worlds_for_the_families_name_the_key():
    with pytest.raises(ValueError, match=r"invalid train.n_envs=2: must be at least the 3 families"):
        deal(2, {"a": 1, "b": 1, "c": 1})


def test_each_slot_flies_its_family_s_world_as_a_batch_of_that_family_alone_would():
    cfg = make_config(setting="map_free")
    weights = {"urban5": 1.0, "grid_city": 1.0, "dynamic": 2.0}
    mix = MixtureVecEnv(8, weights, cfg)
    assert mix.families == ["urban5"] * 2 + ["grid_city"] * 2 + ["dynamic"] * 4
    mix.seed(100)
    obs = mix.reset()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 7, size=(40, 8))
    steps = [mix.step(a) for a in actions]
    start = 0
    for family, k in zip(weights, deal(8, weights)):
        alone = UAVNavVecEnv(k, config=dataclasses.replace(cfg, world=family_world(family, cfg.world)))
        alone.seed(100 + start)
        np.testing.assert_array_equal(alone.reset(), obs[start : start + k])
        for a, (o, r, d, _) in zip(actions, steps):
            o2, r2, d2, _ = alone.step(a[start : start + k])
            np.testing.assert_array_equal(o2, o[start : start + k])
            np.testing.assert_array_equal(r2, r[start : start + k])
            np.testing.assert_array_equal(d2, d[start : start + k])
        start += k
    sims = {family: env.sim for family, env in zip(weights, mix.envs)}
    assert sims["grid_city"].world.layout == "grid" and sims["dynamic"].moving and not sims["urban5"].moving
    assert {s.world.observation for s in sims.values()} == {"lookahead"}  # sensed alike: one policy fits all
    assert mix.action_masks().shape == (8, 7)


def test_the_job_s_mask_margin_reaches_every_family_and_masks_as_a_batch_of_that_family_alone_would():
    cfg = make_config(setting="map_free", world="urban5")
    cfg = dataclasses.replace(cfg, world=dataclasses.replace(cfg.world, mask_margin_m=10.0))
    weights = {"grid_city": 1.0, "dynamic": 1.0}
    mix, plain = MixtureVecEnv(8, weights, cfg), MixtureVecEnv(8, weights, make_config(setting="map_free"))
    alone = [
        UAVNavVecEnv(k, config=dataclasses.replace(cfg, world=family_world(family, cfg.world)))
        for family, k in zip(weights, deal(8, weights))
    ]
    assert {env.sim.config.world.mask_margin_m for env in (*mix.envs, *alone)} == {10.0}
    for env in (mix, plain):
        env.seed(7)
        env.reset()
    for env, start in zip(alone, (0, 4)):
        env.seed(7 + start)
        env.reset()
    differs = 0
    for a in np.random.default_rng(1).integers(0, 7, size=(30, 8)):
        masks = mix.action_masks()
        np.testing.assert_array_equal(masks, np.concatenate([env.action_masks() for env in alone]))
        differs += int((masks != plain.action_masks()).any())
        for env in (mix, plain):
            env.step(a)
        for env, start in zip(alone, (0, 4)):
            env.step(a[start : start + 4])
    assert differs > 0  # the margin masked where the touch bits alone did not


@pytest.mark.e2e  # the run records its git commit
def test_a_mixture_trains_a_model_end_to_end(tmp_path):
    from uavexp import api

    records = api.train(
        [
            "train=quick",
            "eval=quick",
            "train.timesteps=512",
            "train.n_envs=4",
            "eval.episodes=2",
            "eval.obstacles=[5]",
            "render.episodes=0",
            "eval.trajectories=0",
            "+train.worlds={urban5:1,grid_city:1}",
            f"tracking.uri=sqlite:///{tmp_path}/m.db",
        ],
        out_dir=tmp_path / "run",
    )
    assert len(records) == 2 and (tmp_path / "run" / "model.zip").exists()
