"""The climb-and-cruise rule on observation vectors (the heuristic baseline and the ``hinted`` block)."""

from __future__ import annotations

import numpy as np
import pytest

from uavexp.sim.config import WorldConfig
from uavexp.sim.rule import BACKWARD, DOWN, FORWARD, HOVER, LEFT, RIGHT, UP, ClimbCruise

WORLD = WorldConfig()  # 16 rays, 1000 m map, 160 m ceiling, 10 m stride, r_FOV 100 m
R = WORLD.n_rays


def _obs(goal_m, altitude_m=160.0, task_target=True, rays=None):
    """One default-layout observation: the current goal ``goal_m`` (offset, m) and clear sensors but ``rays``."""
    obs = np.zeros(R + 9, dtype=np.float32)
    obs[:R] = 1.0
    for ray, reading_m in (rays or {}).items():
        obs[ray] = reading_m / WORLD.r_fov_m
    at, other = (R, R + 3) if task_target else (R + 3, R)
    obs[at : at + 3] = np.asarray(goal_m) / WORLD.size_m
    obs[other : other + 3] = [0.3, -0.3, 0.0]  # the other goal elsewhere: the rule must not follow it
    obs[R + 7] = float(task_target)
    obs[R + 8] = altitude_m / WORLD.h_max_m
    return obs


@pytest.mark.parametrize(
    ("goal", "altitude", "expected"),
    [
        ([400.0, 100.0, 0.0], 50.0, UP),  # below the ceiling: climb first
        ([400.0, 100.0, 0.0], 160.0, FORWARD),  # at it: the longer axis, +x
        ([-400.0, 100.0, 0.0], 160.0, BACKWARD),
        ([100.0, 400.0, 0.0], 160.0, LEFT),  # +y is left
        ([100.0, -400.0, 0.0], 160.0, RIGHT),
        ([2.0, -3.0, -60.0], 160.0, DOWN),  # over the goal: descend to it
        ([2.0, -3.0, 30.0], 100.0, UP),
        ([2.0, -3.0, 1.0], 100.0, HOVER),  # at the goal
    ],
)
def test_the_rule_climbs_cruises_the_longer_axis_and_descends(goal, altitude, expected):
    rule = ClimbCruise(WORLD)
    assert rule.actions(_obs(goal, altitude)[None]).tolist() == [expected]
    assert rule.actions(_obs(goal, altitude, task_target=False)[None]).tolist() == [expected]  # the station's goal


def test_the_rule_switches_axis_when_the_ray_ahead_is_blocked_and_the_other_axis_still_helps():
    rule = ClimbCruise(WORLD)
    ahead = {0: 12.0}  # +x: a building 12 m ahead, closer than 1.5 strides
    assert rule.actions(_obs([400.0, 100.0, 0.0], rays=ahead)[None]).tolist() == [LEFT]
    assert rule.actions(_obs([400.0, 2.0, 0.0], rays=ahead)[None]).tolist() == [FORWARD]  # no y left to gain
    assert rule.actions(_obs([400.0, 100.0, 0.0], rays={0: 20.0})[None]).tolist() == [FORWARD]  # far enough
    behind = {R // 4: 5.0}  # +y blocked, flying +y first
    assert rule.actions(_obs([-100.0, 400.0, 0.0], rays=behind)[None]).tolist() == [BACKWARD]


def test_the_rule_is_vectorised_row_by_row():
    rule = ClimbCruise(WORLD)
    rows = [_obs([400.0, 100.0, 0.0], 50.0), _obs([100.0, -400.0, 0.0]), _obs([2.0, -3.0, -60.0])]
    assert rule.actions(np.stack(rows)).tolist() == [UP, RIGHT, DOWN]


def test_the_rule_refuses_the_paper_observation_naming_what_it_lacks():
    with pytest.raises(ValueError, match="task flag and altitude"):
        ClimbCruise(WorldConfig(observation="paper"))
