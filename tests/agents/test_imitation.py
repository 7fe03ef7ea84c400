"""The heuristic warm start: the policy learns the teacher's actions and the critic its returns."""

from __future__ import annotations

import numpy as np
import pytest
from sb3_contrib import RecurrentPPO
from stable_baselines3 import DQN, PPO

from uavexp.agents import ClimbCruisePolicy
from uavexp.agents.imitation import _returns, imitate
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.sim import make_config


def _agreement(model, teacher, obs: np.ndarray) -> float:
    mine, _ = model.predict(obs, deterministic=True)
    theirs, _ = teacher.predict(obs)
    return float(np.mean(mine == theirs))


def test_the_policy_learns_to_act_as_the_teacher_on_worlds_it_did_not_train_on():
    cfg = make_config(n_obstacles=5)
    env = UAVNavVecEnv(8, config=cfg)
    env.seed(0)
    teacher = ClimbCruisePolicy(cfg)
    model = PPO("MlpPolicy", env, n_steps=64, seed=0)
    # Held-out observations: the teacher's flights on other worlds.
    other = UAVNavVecEnv(8, config=cfg)
    other.seed(500)
    obs, held = other.reset(), []
    for _ in range(64):
        held.append(obs)
        obs = other.step(teacher.predict(obs)[0])[0]
    held_out = np.concatenate(held)
    before = _agreement(model, teacher, held_out)
    stats = imitate(model, env, teacher, steps=4096, epochs=20, batch_size=128, seed=0)
    after = _agreement(model, teacher, held_out)
    assert after > max(0.6, before + 0.3), (before, after, stats)
    assert stats["episodes"] > 0 and 0.5 < stats["teacher_completion"] <= 1.0
    assert not model.policy.training  # left in evaluation mode, as SB3 leaves it between updates


def test_the_critic_learns_the_returns_of_the_teacher_s_episodes():
    cfg = make_config(n_obstacles=5)
    env = UAVNavVecEnv(8, config=cfg)
    env.seed(0)
    model = PPO("MlpPolicy", env, n_steps=64, seed=0)
    teacher = ClimbCruisePolicy(cfg)
    short = imitate(model, env, teacher, steps=2048, epochs=1, batch_size=128, seed=0)
    env.seed(0)
    longer = imitate(model, env, teacher, steps=2048, epochs=20, batch_size=128, seed=0)
    assert longer["value_loss"] < short["value_loss"], (short, longer)


def test_returns_stop_at_each_episode_s_end_and_are_unknown_after_the_last():
    rewards = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    dones = np.array([[False, True], [True, False], [False, False], [False, True]])
    ret, known = _returns(rewards, dones, 0.9)
    np.testing.assert_allclose(ret[:, 0], [1.9, 1.0, 1.9, 1.0])
    np.testing.assert_allclose(ret[:, 1], [2.0, 2.0 + 0.9 * 2.0 + 0.81 * 2.0, 2.0 + 0.9 * 2.0, 2.0])
    assert known.tolist() == [[True, True], [True, True], [False, True], [False, True]]


@pytest.mark.parametrize("cls", [DQN, RecurrentPPO], ids=["dqn", "recurrent_ppo"])
def test_a_policy_that_is_no_feed_forward_actor_critic_is_refused(cls):
    cfg = make_config(n_obstacles=0)
    env = UAVNavVecEnv(2, config=cfg)
    policy = "MlpLstmPolicy" if cls is RecurrentPPO else "MlpPolicy"
    model = cls(policy, env, seed=0)
    with pytest.raises(ValueError, match="actor-critic policy over single observations"):
        imitate(model, env, ClimbCruisePolicy(cfg), steps=64)


def test_fewer_steps_than_worlds_are_refused():
    cfg = make_config(n_obstacles=0)
    env = UAVNavVecEnv(4, config=cfg)
    with pytest.raises(ValueError, match="at least one step per world: steps=3 < 4"):
        imitate(PPO("MlpPolicy", env, n_steps=8, seed=0), env, ClimbCruisePolicy(cfg), steps=3)


def test_the_imitation_pull_fades_to_none_at_its_last_step():
    from uavexp.agents.imitation import KeepImitating, demonstrate

    cfg = make_config(n_obstacles=0)
    env = UAVNavVecEnv(4, config=cfg)
    demos = demonstrate(env, ClimbCruisePolicy(cfg), 256, gamma=0.99)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0)  # 128 steps per rollout

    class Counted(KeepImitating):  # records the imitation updates taken after each of PPO's updates
        seen: list[int] = []

        def _on_rollout_start(self) -> None:
            before = self.updates
            super()._on_rollout_start()
            self.seen.append(self.updates - before)

    pull = Counted(demos, steps=512, batches=8, batch_size=32)
    model.learn(1024, callback=pull)
    # After the updates at 128, 256, 384 steps: 8 x (1 - t/512) batches, then none from 512 on.
    assert pull.seen == [0, 6, 4, 2, 0, 0, 0, 0], pull.seen
