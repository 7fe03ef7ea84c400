"""sb3-contrib's MaskablePPO and RecurrentPPO: the mask is the lookahead's box-touch bits, a masked policy
never touches a box, a recurrent policy's state starts afresh with each episode."""

from __future__ import annotations

import numpy as np
import pytest

from uavexp.agents.learned import make_model
from uavexp.config import AlgoConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.experiment.evaluate import Acting, run_episodes
from uavexp.sim.config import make_config
from uavexp.sim.observation import observation_layout

pytest.importorskip("sb3_contrib")
CONFIG = make_config(n_obstacles=10, observation="lookahead", metric="planner")


def test_the_action_masks_are_the_lookaheads_box_touch_bits_and_hover():
    env = UAVNavVecEnv(32, config=CONFIG)
    env.seed(0)
    obs = env.reset()
    for _ in range(30):
        masks = env.action_masks()
        names = [name for name, _ in observation_layout("lookahead", CONFIG.world.n_rays)]
        at = sum(n for name, n in observation_layout("lookahead", CONFIG.world.n_rays)[: names.index("blocked_next")])
        np.testing.assert_array_equal(masks[:, :6], obs[:, at : at + 6] < 0.5)
        assert masks[:, 6].all()
        assert [m.tolist() for m in env.env_method("action_masks", indices=[3, 5])] == masks[[3, 5]].tolist()
        obs, *_ = env.step(np.random.default_rng(0).integers(0, 7, 32))


@pytest.mark.e2e
def test_a_masked_policy_never_collides_on_static_boxes():
    env = UAVNavVecEnv(4, config=CONFIG)
    model = make_model(AlgoConfig(name="maskable_ppo"), env, seed=0)  # untrained: its argmax is any action
    records = run_episodes(model, CONFIG, 10, range(1000, 1016), batch_size=16)
    assert len(records) == 16 and (records["outcome"] != "collision").all()
    unmasked = make_model(AlgoConfig(name="ppo"), env, seed=0)
    assert (run_episodes(unmasked, CONFIG, 10, range(1000, 1016), batch_size=16)["outcome"] == "collision").any()


class _Recorder:
    """Records the episode starts it is given, acts hover."""

    def __init__(self) -> None:
        self.starts: list[list[bool]] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.starts.append(np.asarray(episode_start).tolist())
        return np.full(len(obs), 6), (state or 0) + 1


def test_acting_passes_the_state_on_and_flags_each_episodes_first_step():
    policy = _Recorder()
    acting = Acting(policy, 3)
    obs = np.zeros((3, 4), dtype=np.float32)
    acting(obs, None, True)  # type: ignore[arg-type]  (no masks asked: the simulator is not read)
    acting(obs, None, True)  # type: ignore[arg-type]
    acting.started([1])
    acting(obs, None, True)  # type: ignore[arg-type]
    assert policy.starts == [[True, True, True], [False, False, False], [False, True, False]]
    assert acting.state == 3


def test_a_recurrent_policy_evaluates_and_its_state_spans_the_batch():
    short = make_config(CONFIG, max_steps=40)  # untrained, it flies to the step limit
    env = UAVNavVecEnv(4, config=short)
    model = make_model(AlgoConfig(name="recurrent_ppo", policy="MlpLstmPolicy"), env, seed=0)
    records = run_episodes(model, short, 5, range(2000, 2006), batch_size=3)
    assert sorted(records["episode_seed"]) == list(range(2000, 2006))
