"""The evaluation protocol on several processes: the same records, tables and files as on one."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest
import torch

from uavexp import api
from uavexp.agents import ClimbCruisePolicy, RandomPolicy
from uavexp.config import EvalConfig, RenderConfig
from uavexp.experiment.evaluate import evaluate
from uavexp.experiment.flights import fly, fly_many
from uavexp.experiment.protocol import compute
from uavexp.policies import load_policy

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def shipped():
    return load_policy()


def test_sharded_evaluation_gives_the_records_of_one_process(shipped):
    cfg = shipped.config.sim()
    one = evaluate(shipped.model, cfg, [0, 10], 40, 1_000_000, batch_size=16)
    two = evaluate(shipped.model, cfg, [0, 10], 40, 1_000_000, batch_size=16, workers=2)
    three = evaluate(shipped.model, cfg, [0, 10], 40, 1_000_000, batch_size=16, workers=3)
    pd.testing.assert_frame_equal(one, two)
    pd.testing.assert_frame_equal(one, three)
    assert one["episode_seed"].tolist() == [*range(1_000_000, 1_000_040)] * 2


def test_a_policy_that_draws_random_numbers_is_not_sharded():
    cfg = api.config([]).sim()
    one = evaluate(RandomPolicy(3), cfg, [5], 30, 7, batch_size=8)
    two = evaluate(RandomPolicy(3), cfg, [5], 30, 7, batch_size=8, workers=2)
    pd.testing.assert_frame_equal(one, two)  # one process, one stream of draws, whatever the workers


def test_batched_flights_are_the_flights_alone(shipped):
    cfg = shipped.config.sim()
    episodes = [(10, 1_000_003), (0, 1_000_000), (10, 1_000_001), (5, 1_000_002)]
    for f, (n, seed) in zip(fly_many(shipped.model, cfg, episodes), episodes):
        alone = fly(shipped.model, cfg, n, seed)
        assert (f.n_obstacles, f.seed, f.outcome, f.steps) == (n, seed, alone.outcome, alone.steps)
        assert (f.path == alone.path).all() and (f.battery == alone.battery).all()
        assert (f.task_target == alone.task_target).all()
        assert (f.sim.pos[0] == f.path[-1]).all() and f.sim.num_worlds == 1  # its world, alone, at its end


@pytest.mark.parametrize("learned", [False, True], ids=["heuristic", "shipped"])
def test_compute_on_two_and_three_processes_writes_what_one_does(tmp_path, shipped, learned):
    cfg = dataclasses.replace(
        shipped.config if learned else api.config([]),
        eval=EvalConfig(obstacles=[0, 10], episodes=12, trajectories=2),
        render=RenderConfig(episodes=1),
    )
    policy = shipped.model if learned else ClimbCruisePolicy(cfg.sim())
    one = compute(policy, cfg, tmp_path / "one", workers=1)
    names = {k: [p.name for p in v] for k, v in one.files.items()}
    assert names["figures"] == ["trajectories.png"] and len(names["replays"]) >= 4
    for n in (2, 3):
        more = compute(policy, cfg, tmp_path / str(n), workers=n)
        pd.testing.assert_frame_equal(one.records, more.records)
        assert one.table == more.table
        assert names == {k: [p.name for p in v] for k, v in more.files.items()}
        for folder, paths in more.files.items():
            for p in paths:
                assert p.is_file() and p.stat().st_size > 0 and p.parent.name in (folder, str(n))
        trajectories = (tmp_path / str(n) / "figures" / "trajectories.png").read_bytes()
        assert trajectories == (tmp_path / "one" / "figures" / "trajectories.png").read_bytes()  # the same figure
