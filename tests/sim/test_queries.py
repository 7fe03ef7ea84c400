"""What masked policies ask of the simulation: the action masks, with the world's clearance around the boxes."""

from __future__ import annotations

import pytest
from conftest import make_env, reset_to

from uavexp.sim.rule import BACKWARD, FORWARD, HOVER


def _env(margin: float, face: float, speed: float = 0.0):
    """A UAV hovering at (100, 100, 50); a box whose near face is ``face`` m ahead of it along +x (a 10 m move
    ends at x = 110), moving toward it at ``speed`` m/s."""
    env = make_env(mask_margin_m=margin, n_obstacles=1)
    box = [100.0 + face, 80.0, 20.0, 40.0, 100.0]
    reset_to(env, start=[100.0, 100.0, 50.0], obstacles=[box], obstacle_velocities=[[-speed, 0.0]], battery=1.0)
    return env


@pytest.mark.parametrize(
    ("margin", "face", "forward_allowed"),
    [(0.0, 13.0, True), (2.0, 13.0, True), (5.0, 13.0, False), (0.0, 9.0, False), (5.0, 30.0, True)],
)
def test_a_move_is_masked_when_it_passes_nearer_to_a_box_than_the_margin(margin, face, forward_allowed):
    masks = _env(margin, face).action_masks()
    assert bool(masks[FORWARD]) is forward_allowed
    assert masks[BACKWARD] and masks[HOVER]  # away from the box, and hover always


def test_the_margin_keeps_a_masked_move_clear_of_a_box_that_moves_into_its_path():
    # The box's face moves from 115 to 109 before the UAV moves: the +x move (to 110) collides, unmasked.
    env = _env(0.0, 15.0, speed=6.0)
    assert env.action_masks()[FORWARD] and env.step(FORWARD)[4]["outcome"] == "collision"
    # With a clearance of the box's step (6 m) the mask forbids that move, and hovering is clear.
    env = _env(6.0, 15.0, speed=6.0)
    assert not env.action_masks()[FORWARD] and env.step(HOVER)[4]["outcome"] is None


def test_without_a_margin_the_masks_are_the_box_touch_bits():
    env = _env(0.0, 9.0)
    assert (env.action_masks()[:6] == ~env.sim.blocked_actions()[0, :6]).all()
