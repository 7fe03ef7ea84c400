"""A warm start for an actor-critic policy: behaviour cloning of a teacher (the climb-and-cruise heuristic)
on the training worlds, before the RL algorithm takes over.

The teacher flies ``steps`` env steps of the training batch; the policy learns its actions (cross-entropy)
and, from the same flights, the discounted returns of the training reward (the critic's regression), so that
the first policy-gradient updates start from the teacher's behaviour with a critic that values it. The
teacher reads what the policy reads, the observation: a warm start from
:class:`uavexp.agents.ClimbCruisePolicy` adds no information the policy lacks (in the map-free setting no
map). The steps count in the run's budget (``uavexp.experiment.train`` trains ``steps`` fewer).

Example (the heuristic's steps on eight worlds; the policy agrees with it on most of them after training):

    >>> import numpy as np
    >>> from stable_baselines3 import PPO
    >>> from uavexp.agents import ClimbCruisePolicy
    >>> from uavexp.envs.sb3 import UAVNavVecEnv
    >>> from uavexp.sim import make_config
    >>> cfg = make_config(n_obstacles=5)
    >>> env = UAVNavVecEnv(8, config=cfg)
    >>> model = PPO("MlpPolicy", env, n_steps=64, seed=0)
    >>> stats = imitate(model, env, ClimbCruisePolicy(cfg), steps=2048, epochs=20, batch_size=128, seed=0)
    >>> sorted(stats)
    ['accuracy', 'episodes', 'loss', 'teacher_completion', 'value_loss']
    >>> stats["accuracy"] > 0.5
    True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv


@dataclass
class Demonstrations:
    """A teacher's flights as a training set: the observations and actions of its steps (flattened over steps
    and worlds), the discounted return from each step, whether that return is known (its episode ended within
    the flights), the episodes that ended and how many of them reached the target."""

    obs: th.Tensor
    actions: th.Tensor
    returns: th.Tensor
    known: th.Tensor
    episodes: int
    reached: int


def demonstrate(env: VecEnv, teacher: Any, steps: int, gamma: float) -> Demonstrations:
    """``teacher`` (``predict(obs) -> (actions, state)`` over a batch) flying ``steps // env.num_envs`` steps
    of each world of ``env``, from its reset; the returns discounted by ``gamma``."""
    if steps < env.num_envs:
        raise ValueError(f"a warm start needs at least one step per world: steps={steps} < {env.num_envs}")
    obs_buf, act_buf, rew_buf, done_buf = [], [], [], []
    episodes = reached = 0
    obs = env.reset()
    for _ in range(steps // env.num_envs):
        actions, _ = teacher.predict(obs, deterministic=True)
        actions = np.asarray(actions, dtype=np.int64)
        obs_buf.append(np.asarray(obs, dtype=np.float32))
        act_buf.append(actions)
        obs, rewards, dones, infos = env.step(actions)
        rew_buf.append(np.asarray(rewards, dtype=np.float64))
        done_buf.append(np.asarray(dones, dtype=bool))
        for done, info in zip(dones, infos, strict=True):
            if done:
                episodes += 1
                reached += info.get("outcome") == "success"
    observations = np.stack(obs_buf)  # (steps, worlds, dim)
    returns, known = _returns(np.stack(rew_buf), np.stack(done_buf), gamma)
    return Demonstrations(
        obs=th.as_tensor(observations.reshape(-1, observations.shape[-1])),
        actions=th.as_tensor(np.stack(act_buf).reshape(-1)),
        returns=th.as_tensor(returns.reshape(-1), dtype=th.float32),
        known=th.as_tensor(known.reshape(-1)),
        episodes=episodes,
        reached=reached,
    )


def imitate(
    model: BaseAlgorithm,
    env: VecEnv,
    teacher: Any,
    steps: int,
    epochs: int = 10,
    batch_size: int = 512,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> dict[str, float]:
    """Train ``model``'s policy to act as ``teacher`` (``predict(obs) -> (actions, state)`` over a batch)
    on the env steps of ``env`` flown by the teacher (``steps // env.num_envs`` per world): :func:`demonstrate`,
    then :func:`clone`; what :func:`clone` measured."""
    _actor_critic(model)
    return clone(model, demonstrate(env, teacher, steps, float(getattr(model, "gamma", 0.99))), epochs,
                 batch_size, learning_rate, seed)  # fmt: skip


def clone(
    model: BaseAlgorithm,
    demos: Demonstrations,
    epochs: int = 10,
    batch_size: int = 512,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> dict[str, float]:
    """Train ``model``'s policy on ``demos``: the actor the teacher's actions, the critic the returns that
    are known (each world's steps after its last episode end have none and train the actor only), ``epochs``
    passes in minibatches of ``batch_size`` with an Adam optimizer of its own (``learning_rate``). Returns
    what it measured: the policy's agreement with the teacher's actions on the demonstrations after training
    (``accuracy``), the final cross-entropy (``loss``) and critic loss (``value_loss``), the episodes the
    teacher finished (``episodes``) and the share of them that reached the target (``teacher_completion``).
    """
    policy = _actor_critic(model)
    vf_coef = float(getattr(model, "vf_coef", 0.5))
    # An optimizer of its own: the algorithm's (and its moment estimates) start as they would without a warm start.
    optimizer = th.optim.Adam(policy.parameters(), lr=learning_rate)
    generator = th.Generator().manual_seed(seed)
    total = len(demos.actions)
    loss = value_loss = float("nan")
    for _ in range(epochs):
        order = th.randperm(total, generator=generator)
        for start in range(0, total, batch_size):
            loss, value_loss = clone_step(policy, demos, order[start : start + batch_size], optimizer, vf_coef)
    with th.no_grad():
        agree = 0
        for start in range(0, total, 4096):
            chosen = policy.get_distribution(demos.obs[start : start + 4096]).mode()
            agree += int((chosen == demos.actions[start : start + 4096]).sum())
    return {
        "accuracy": agree / total,
        "loss": loss,
        "value_loss": value_loss,
        "episodes": float(demos.episodes),
        "teacher_completion": demos.reached / demos.episodes if demos.episodes else float("nan"),
    }


def clone_step(
    policy: ActorCriticPolicy, demos: Demonstrations, idx: th.Tensor, optimizer: Any, vf_coef: float
) -> tuple[float, float]:
    """One update of ``policy`` on the demonstrations' steps ``idx``: the teacher's actions' cross-entropy and
    ``vf_coef`` times the critic's squared error on the known returns; the two losses."""
    import torch.nn.functional as F

    policy.set_training_mode(True)
    values, log_prob, _ = policy.evaluate_actions(demos.obs[idx], demos.actions[idx])
    actor = -log_prob.mean()
    known = demos.known[idx]
    critic = F.mse_loss(values.flatten()[known], demos.returns[idx][known]) if bool(known.any()) else values.sum() * 0
    optimizer.zero_grad()
    (actor + vf_coef * critic).backward()
    optimizer.step()
    policy.set_training_mode(False)
    return float(actor.detach()), float(critic.detach())


def _actor_critic(model: BaseAlgorithm) -> ActorCriticPolicy:
    policy = model.policy
    if not isinstance(policy, ActorCriticPolicy) or hasattr(policy, "lstm_actor"):
        raise ValueError(
            f"a warm start trains an actor-critic policy over single observations; {type(model).__name__}'s "
            f"{type(policy).__name__} is not one"
        )
    return policy


class KeepImitating(BaseCallback):
    """An SB3 callback that, after each of the algorithm's updates in the first ``steps`` env steps, takes
    ``batches`` more imitation updates (:func:`clone_step`) on the demonstrations, fewer as training goes on
    (linearly to none at ``steps``): the teacher's behaviour is a pull that fades, not only a start."""

    def __init__(self, demos: Demonstrations, steps: int, batches: int, batch_size: int = 512, seed: int = 0) -> None:
        super().__init__()
        self.demos, self.steps, self.batches, self.batch_size = demos, steps, batches, batch_size
        self.generator = th.Generator().manual_seed(seed)
        self.optimizer: Any = None
        self.updates = 0

    def _on_rollout_start(self) -> None:  # the algorithm's update of the last rollout is done
        if self.model.num_timesteps == 0 or self.model.num_timesteps >= self.steps:
            return
        policy = _actor_critic(self.model)
        if self.optimizer is None:
            self.optimizer = th.optim.Adam(policy.parameters(), lr=1e-4)
        n = round(self.batches * (1 - self.model.num_timesteps / self.steps))
        for _ in range(n):  # the actor only: the critic learns the algorithm's own targets
            idx = th.randint(len(self.demos.actions), (self.batch_size,), generator=self.generator)
            clone_step(policy, self.demos, idx, self.optimizer, vf_coef=0.0)
            self.updates += 1

    def _on_step(self) -> bool:
        return True


def _returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """The discounted return from each step of ``rewards`` (steps x worlds) to its episode's end, and where
    it is known (an end follows within the steps).

    >>> r = np.array([[1.0], [1.0], [1.0]]); d = np.array([[False], [True], [False]])
    >>> ret, known = _returns(r, d, 0.5)
    >>> ret[:, 0].tolist(), known[:, 0].tolist()
    ([1.5, 1.0, 1.0], [True, True, False])
    """
    out = np.zeros_like(rewards)
    known = np.zeros(rewards.shape, dtype=bool)
    running = np.zeros(rewards.shape[1])
    ended = np.zeros(rewards.shape[1], dtype=bool)
    for t in range(len(rewards) - 1, -1, -1):
        running = np.where(dones[t], 0.0, running)
        ended = ended | dones[t]
        running = rewards[t] + gamma * running
        out[t] = running
        known[t] = ended
    return out, known


class CriticFirst(BaseCallback):
    """An SB3 callback that holds the actor of an actor-critic policy fixed (no gradient) in the updates of the
    rollouts within the first ``steps`` env steps of training, so that a warm-started policy keeps the
    teacher's behaviour while its critic learns the algorithm's own value targets; from then on both learn.

    >>> from stable_baselines3 import PPO
    >>> from uavexp.envs.sb3 import UAVNavVecEnv
    >>> model = PPO("MlpPolicy", UAVNavVecEnv(2), n_steps=32, batch_size=64, n_epochs=1, seed=0)
    >>> before = [p.detach().clone() for p in actor_parameters(model.policy)]
    >>> _ = model.learn(64, callback=CriticFirst(64))
    >>> all(th.equal(a, b) for a, b in zip(before, actor_parameters(model.policy)))
    True
    >>> _ = model.learn(64, callback=CriticFirst(64), reset_num_timesteps=False)
    >>> all(th.equal(a, b) for a, b in zip(before, actor_parameters(model.policy)))
    False
    """

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _hold(self, held: bool) -> None:
        policy = self.model.policy
        assert isinstance(policy, ActorCriticPolicy), "CriticFirst holds the actor of an actor-critic policy"
        for p in actor_parameters(policy):
            p.requires_grad_(not held)

    def _on_training_start(self) -> None:
        self._hold(self.model.num_timesteps < self.steps)

    def _on_rollout_end(self) -> None:
        self._hold(self.model.num_timesteps <= self.steps)  # the update of the rollout just collected: held if
        # the rollout ended within the first ``steps``

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._hold(False)


def actor_parameters(policy: ActorCriticPolicy) -> list[Any]:
    """The parameters of ``policy``'s actor that its critic does not share: the action head, the policy branch of
    the MLP extractor and, when the features extractors are separate, the actor's."""
    parts = [policy.action_net, policy.mlp_extractor.policy_net]
    if not policy.share_features_extractor:
        parts.append(policy.pi_features_extractor)
    return [p for part in parts for p in part.parameters()]
