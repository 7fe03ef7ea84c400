"""One episode loop: a flight is the evaluation's episode of its seed, traced."""

from __future__ import annotations

import numpy as np
import pytest

from uavexp.agents import ClimbCruisePolicy
from uavexp.experiment.evaluate import fly_episodes, run_episodes
from uavexp.experiment.flights import fly_many
from uavexp.sim import make_config


@pytest.mark.parametrize("world", ["urban10", "dynamic"])
def test_a_flight_is_the_evaluated_episode_of_its_seed(world):
    cfg = make_config(world=world, setting="map_free")
    policy = ClimbCruisePolicy(cfg)
    seeds = list(range(2_000_000, 2_000_012))
    records = run_episodes(policy, cfg, cfg.world.n_obstacles, seeds, batch_size=5).set_index("episode_seed")
    flights = fly_episodes(policy, cfg, cfg.world.n_obstacles, seeds[::-1])
    assert [f.seed for f in flights] == seeds[::-1]  # in the order asked for
    for f in flights:
        r = records.loc[f.seed]
        assert (f.outcome, f.steps) == (r["outcome"], r["steps"])
        legs = np.linalg.norm(np.diff(f.path, axis=0), axis=1).sum()
        assert legs == pytest.approx(r["path_length_m"], rel=1e-9, abs=1e-6)
        assert f.battery[0] == pytest.approx(r["initial_battery"]) and len(f.task_target) == f.steps + 1
        np.testing.assert_array_equal(f.sim.pos[0], f.path[-1])  # the world kept in its final state


def test_fly_many_gives_the_flights_in_the_order_of_the_episodes_across_counts():
    cfg = make_config(setting="map_free")
    episodes = [(10, 7), (0, 3), (10, 5), (0, 3)]
    flights = fly_many(ClimbCruisePolicy(cfg), cfg, episodes)
    assert [(f.n_obstacles, f.seed) for f in flights] == episodes
    assert flights[1] is flights[3]  # the same episode is flown once
