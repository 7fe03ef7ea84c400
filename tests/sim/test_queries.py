"""What masked policies ask of the simulation: the action masks, with the world's clearance around the boxes."""

from __future__ import annotations

import pytest
from conftest import make_env, reset_to

from uavexp.sim.rule import BACKWARD, FORWARD, HOVER


def _env(margin: float, face: float, speed: float = 0.0, moving_only: bool = False):
    """A UAV hovering at (100, 100, 50); a box whose near face is ``face`` m ahead of it along +x (a 10 m move
    ends at x = 110), moving toward it at ``speed`` m/s."""
    env = make_env(mask_margin_m=margin, n_obstacles=1, mask_margin_moving_only=moving_only)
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


def test_with_a_margin_hover_is_masked_beside_a_box_and_the_uav_may_move_away():
    masks = _env(5.0, 3.0).action_masks()  # the box's face 3 m ahead: a box moving 5 m per step would reach it
    assert not masks[HOVER] and not masks[FORWARD]
    assert masks[BACKWARD]  # away: its second half (90-95 m) is clear by the margin


@pytest.mark.parametrize("speed", [0.0, 3.0])
def test_the_margin_of_the_moving_boxes_only_leaves_a_box_at_rest_to_the_touch_bits(speed):
    moving_only, everywhere = _env(5.0, 3.0, speed, moving_only=True), _env(5.0, 3.0, speed)
    assert not everywhere.action_masks()[HOVER]  # the margin around every box: hover beside it is masked
    masks = moving_only.action_masks()
    assert bool(masks[HOVER]) is (speed == 0)  # around a box at rest, none: the touch bits' mask
    if speed == 0:
        exact = ~moving_only.sim.blocked_actions()[0]
        exact[HOVER] = True
        assert (masks == exact).all()
    else:
        assert (masks == everywhere.action_masks()).all()


def test_a_world_where_no_action_is_clear_by_the_margin_falls_back_to_the_touch_bits():
    env = _env(2000.0, 13.0)  # every point of the airspace is within 2 km of the box
    exact = ~env.sim.blocked_actions()[0]
    exact[HOVER] = True
    assert (env.action_masks() == exact).all()


def test_without_a_margin_the_masks_are_the_box_touch_bits():
    env = _env(0.0, 9.0)
    assert (env.action_masks()[:6] == ~env.sim.blocked_actions()[0, :6]).all()


def _collisions_of_a_random_masked_policy(
    margin: float, worlds: int = 512, steps: int = 150, moving_only: bool = False
) -> int:
    """Collisions of uniformly random allowed actions on ``worlds`` dynamic worlds (half the boxes moving at
    1-5 m/s) in ``steps`` steps, each world's first episode only."""
    import numpy as np
    import yaml

    from uavexp.sim.config import make_config
    from uavexp.sim.core import BatchSim
    from uavexp.tracking import project_root

    family = yaml.safe_load((project_root() / "conf" / "world" / "dynamic.yaml").read_text())
    sim = BatchSim(make_config(mask_margin_m=margin, mask_margin_moving_only=moving_only, **family), worlds)
    sim.reset_worlds(list(range(worlds)), rngs=[np.random.default_rng(i) for i in range(worlds)])
    rng, flying, collisions = np.random.default_rng(0), np.ones(worlds, dtype=bool), 0
    for _ in range(steps):
        masks = sim.action_masks()
        actions = (rng.random(masks.shape) * masks).argmax(axis=1)  # uniform among the allowed ones
        result = sim.step(actions)
        ended = flying & result.terminated
        collisions += sum(sim.info(int(i))["outcome"] == "collision" for i in np.flatnonzero(ended))
        flying &= ~(result.terminated | result.truncated)
    return collisions


def test_a_margin_of_two_box_steps_keeps_a_random_masked_policy_clear_of_moving_boxes():
    # The touch bits alone let boxes that move during the step hit the UAV; 10 m, twice a box's fastest step,
    # keeps it clear of nearly all (on the AMD EPYC: 44 collisions with the touch bits, 14 with a 5 m margin,
    # 4 with 10 m).
    touch, margin = _collisions_of_a_random_masked_policy(0.0), _collisions_of_a_random_masked_policy(10.0)
    assert touch >= 10 and margin <= touch / 4, (touch, margin)
    # Around the moving boxes only (the boxes at rest cannot run into a move the touch bits allow): as clear.
    assert _collisions_of_a_random_masked_policy(10.0, moving_only=True) <= touch / 4
