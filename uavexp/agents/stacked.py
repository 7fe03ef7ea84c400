"""Training seeds as a batch dimension: several PPO models of one configuration updated in one pass.

A PPO update of the recipe's small networks (two layers of 128 for the actor and for the critic, minibatches
of 128) costs more in per-call overhead than in arithmetic: every minibatch is some 60 torch calls of a few
microseconds each, whatever the batch. :func:`stacked_update` runs SB3's ``PPO.train`` for K models at once:
each layer of the K models stacked into one batched matrix product (``torch.baddbmm``), the K losses summed
(the models share no parameter, so each model's gradient is its own loss's), the gradients clipped per
model, and one Adam step over all the models' parameters (Adam is elementwise: the same step as each model's
own optimizer, whose state it shares). Each model keeps its own parameters, optimizer state, rollout buffer,
logger and minibatch permutations (its own ``numpy`` generator), so it saves, loads, evaluates and logs as a
model trained alone. The results per model are those of SB3's update to float rounding for the same
permutations (tests/agents/test_stacked.py); with another generator they are the same in distribution.

:func:`learn_stacked` is SB3's ``OnPolicyAlgorithm.learn`` for K models: each collects its rollout on its own
env (with its own callback), then one stacked update for all.

Example:
    >>> from stable_baselines3 import PPO
    >>> from uavexp.envs.sb3 import UAVNavVecEnv
    >>> models = [PPO("MlpPolicy", UAVNavVecEnv(4, n_obstacles=0), n_steps=16, batch_size=32, n_epochs=1, seed=s)
    ...           for s in (0, 1)]
    >>> _ = learn_stacked(models, total_timesteps=64)
    >>> [m.num_timesteps for m in models], [m._n_updates for m in models]
    ([64, 64], [1, 1])
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import explained_variance
from torch import nn

#: The hyperparameters that must be equal across the stacked models (their update runs as one).
SHARED = ("n_epochs", "batch_size", "n_steps", "ent_coef", "vf_coef", "max_grad_norm", "normalize_advantage")


def _masked(model: Any) -> bool:
    """Whether ``model`` is sb3-contrib's MaskablePPO (imported only where sb3-contrib already is)."""
    import sys

    if "sb3_contrib" not in sys.modules:
        return False
    from sb3_contrib import MaskablePPO

    return type(model) is MaskablePPO


def check_stackable(models: Sequence[Any]) -> None:
    """A clear ValueError unless ``models`` can be updated together: all SB3 ``PPO`` or all sb3-contrib
    ``MaskablePPO`` (not subclasses) with an ``MlpPolicy`` on a discrete action space (separate actor and
    critic layers on shared flattened features), the same :data:`SHARED` hyperparameters, the same layer
    shapes, no value clipping and no KL early stop."""
    if not models:
        raise ValueError("stacked training needs at least one model")
    for m in models:
        if type(m) is not PPO and not _masked(m):
            raise ValueError(f"stacked training is for PPO and MaskablePPO only, not {type(m).__name__}")
        if type(m) is not type(models[0]):
            raise ValueError(f"stacked models are of one class, not {type(models[0]).__name__} and {type(m).__name__}")
        policy = m.policy
        mlp = isinstance(policy, ActorCriticPolicy) or _masked(m)
        if not mlp or not isinstance(getattr(policy, "features_extractor", None), FlattenExtractor):
            raise ValueError("stacked training needs an MlpPolicy (flattened observations)")
        if not policy.share_features_extractor:
            raise ValueError("stacked training needs the actor and the critic on shared (flattened) features")
        if m.action_space.__class__.__name__ != "Discrete":
            raise ValueError(f"stacked training needs a discrete action space, not {m.action_space}")
        if m.clip_range_vf is not None or m.target_kl is not None:
            raise ValueError("stacked training supports neither clip_range_vf nor target_kl")
    for name in SHARED:
        values = {getattr(m, name) for m in models}
        if len(values) > 1:
            raise ValueError(f"stacked models differ in {name}: {sorted(values)}")
    shapes = {tuple(tuple(p.shape) for p in m.policy.parameters()) for m in models}
    if len(shapes) > 1:
        raise ValueError("stacked models differ in their layers' shapes")
    if len({m.rollout_buffer.n_envs for m in models}) > 1:
        raise ValueError("stacked models differ in their number of envs")


def _stacked_mlp(net: nn.Sequential, x: th.Tensor, weights: dict[int, tuple[th.Tensor, th.Tensor]]) -> th.Tensor:
    """The K models' layers, of ``net``'s structure, on ``x`` (K, B, in): each linear layer one batched product
    with the models' stacked weights (``weights`` by layer position), each activation ``net``'s own module
    (elementwise, parameter-free)."""
    for i, layer in enumerate(net):
        if isinstance(layer, nn.Linear):
            w, b = weights[i]
            x = th.baddbmm(b, x, w)
        else:
            x = layer(x)
    return x


def _stack_linear(layers: Sequence[nn.Linear]) -> tuple[th.Tensor, th.Tensor]:
    """(K, in, out) weights and (K, 1, out) biases of K linear layers, differentiable into each layer."""
    w = th.stack([layer.weight for layer in layers]).transpose(1, 2)
    b = th.stack([layer.bias for layer in layers]).unsqueeze(1)
    return w, b


def _weights(nets: Sequence[nn.Sequential]) -> dict[int, tuple[th.Tensor, th.Tensor]]:
    out = {}
    for i, layer in enumerate(nets[0]):
        if isinstance(layer, nn.Linear):
            out[i] = _stack_linear([net[i] for net in nets])  # type: ignore[misc]
    return out


class StackedOptimizer:
    """One Adam step over the parameters of K models whose optimizers are Adam with the same settings: one
    fused step, each parameter's state the one its model's optimizer holds (so a saved model keeps its
    optimizer's moments)."""

    def __init__(self, models: Sequence[Any]) -> None:
        optimizers = [m.policy.optimizer for m in models]
        if any(type(o) is not th.optim.Adam or len(o.param_groups) != 1 for o in optimizers):
            raise ValueError("stacked training needs each model's optimizer to be one Adam group")
        settings = [{k: v for k, v in o.param_groups[0].items() if k not in ("params", "lr")} for o in optimizers]
        if any(s != settings[0] for s in settings):
            raise ValueError("stacked models' optimizers differ in their settings")
        params = [p for o in optimizers for p in o.param_groups[0]["params"]]
        # torch's fused CPU kernel: one pass per tensor instead of a dozen multi-tensor calls (0.29 against
        # 0.88 ms a step over three recipe models' 36 tensors); the same update to float rounding.
        group: dict[str, Any] = {**settings[0], "foreach": None, "fused": True}
        self.optimizer = th.optim.Adam(params, lr=optimizers[0].param_groups[0]["lr"], **group)
        for o in optimizers:
            for p in o.param_groups[0]["params"]:
                self.optimizer.state[p] = o.state[p]  # the same dict: Adam fills it in place
        self.optimizers = optimizers
        self.groups = [list(o.param_groups[0]["params"]) for o in optimizers]

    def step(self, max_grad_norm: float) -> None:
        """Clip each model's gradients to ``max_grad_norm`` (``clip_grad_norm_``'s rule, per model), then one
        Adam step at the models' current learning rate."""
        lrs = {o.param_groups[0]["lr"] for o in self.optimizers}
        if len(lrs) > 1:
            raise ValueError(f"stacked models' learning rates differ: {sorted(lrs)}")
        self.optimizer.param_groups[0]["lr"] = lrs.pop()
        grads = [p.grad for group in self.groups for p in group if p.grad is not None]
        per_model = len(grads) // len(self.groups)
        norms = th.stack(th._foreach_norm(grads)).view(len(self.groups), per_model)
        total = th.linalg.vector_norm(norms, 2.0, dim=1)
        coef = th.clamp(max_grad_norm / (total + 1e-6), max=1.0)
        th._foreach_mul_(grads, [coef[k] for k in range(len(self.groups)) for _ in range(per_model)])
        self.optimizer.step()

    def zero_grad(self) -> None:
        self.optimizer.zero_grad(set_to_none=True)


def _flat(buffer: Any, name: str) -> th.Tensor:
    """The buffer's array ``name`` as a tensor of (steps x envs) rows, env-major as SB3's ``get`` orders it."""
    array = getattr(buffer, name)
    if not buffer.generator_ready:
        array = buffer.swap_and_flatten(array)
    return th.as_tensor(np.ascontiguousarray(array))


def stacked_update(models: Sequence[Any], rngs: Sequence[np.random.Generator], optimizer: StackedOptimizer) -> None:
    """One PPO update (SB3's ``PPO.train``, sb3-contrib's ``MaskablePPO.train`` with each sample's action mask)
    of each model on its full rollout buffer, computed together; each
    model's minibatch order from its generator in ``rngs`` (one permutation per epoch, as SB3 draws one from
    ``np.random``); each model's logger records SB3's ``train/*`` values."""
    k_models = len(models)
    first = models[0]
    for m in models:
        m.policy.set_training_mode(True)
        m._update_learning_rate(m.policy.optimizer)
    clip_range = float(first.clip_range(first._current_progress_remaining))
    buffers = [m.rollout_buffer for m in models]
    obs = th.stack([_flat(b, "observations") for b in buffers]).float()
    actions = th.stack([_flat(b, "actions") for b in buffers]).reshape(k_models, -1).long()
    old_log_prob = th.stack([_flat(b, "log_probs") for b in buffers]).reshape(k_models, -1)
    advantages_all = th.stack([_flat(b, "advantages") for b in buffers]).reshape(k_models, -1)
    returns_all = th.stack([_flat(b, "returns") for b in buffers]).reshape(k_models, -1)
    masked = _masked(first)
    masks_all = th.stack([_flat(b, "action_masks") for b in buffers]).bool() if masked else None
    n = obs.shape[1]
    batch = first.batch_size
    rows = th.arange(k_models).unsqueeze(1)
    policies = [m.policy for m in models]
    sums = th.zeros(4, k_models)  # policy, value, entropy losses and clip fraction summed over minibatches
    count = 0
    kl_last = th.zeros(k_models)
    kl_count = 0
    loss = th.zeros(k_models)
    for _ in range(first.n_epochs):
        perms = th.as_tensor(np.stack([rng.permutation(n) for rng in rngs]))
        kl_last.zero_()
        kl_count = 0
        for start in range(0, n, batch):
            idx = perms[:, start : start + batch]
            x = obs[rows, idx]
            pi_w = _weights([p.mlp_extractor.policy_net for p in policies])
            vf_w = _weights([p.mlp_extractor.value_net for p in policies])
            latent_pi = _stacked_mlp(policies[0].mlp_extractor.policy_net, x, pi_w)
            latent_vf = _stacked_mlp(policies[0].mlp_extractor.value_net, x, vf_w)
            aw, ab = _stack_linear([cast(nn.Linear, p.action_net) for p in policies])
            vw, vb = _stack_linear([p.value_net for p in policies])
            logits = th.baddbmm(ab, latent_pi, aw)
            values = th.baddbmm(vb, latent_vf, vw).squeeze(-1)
            mask = None if masks_all is None else masks_all[rows, idx]
            if mask is not None:  # MaskableCategorical: a masked-out action's logit -1e8
                logits = th.where(mask, logits, th.tensor(-1e8, dtype=logits.dtype))
            # Categorical(logits=...): normalise; log_prob gathers; entropy = -sum(clamp(logits) * softmax), a
            # masked-out action's term 0 (MaskableCategorical.entropy: logits * probs where unmasked).
            logits = logits - logits.logsumexp(dim=-1, keepdim=True)
            log_prob = logits.gather(-1, actions[rows, idx].unsqueeze(-1)).squeeze(-1)
            if mask is None:
                p_log_p = th.clamp(logits, min=th.finfo(logits.dtype).min) * th.softmax(logits, dim=-1)
            else:
                p_log_p = th.where(mask, logits * th.softmax(logits, dim=-1), th.tensor(0.0))
            entropy = -p_log_p.sum(-1)
            advantages = advantages_all[rows, idx]
            # MaskablePPO normalises every minibatch; PPO only those of more than one sample.
            if first.normalize_advantage and (masked or idx.shape[1] > 1):
                advantages = (advantages - advantages.mean(1, keepdim=True)) / (advantages.std(1, keepdim=True) + 1e-8)
            old = old_log_prob[rows, idx]
            ratio = th.exp(log_prob - old)
            policy_loss = -th.min(advantages * ratio, advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range))
            policy_loss = policy_loss.mean(1)
            value_loss = ((returns_all[rows, idx] - values) ** 2).mean(1)
            entropy_loss = -entropy.mean(1)
            loss = policy_loss + first.ent_coef * entropy_loss + first.vf_coef * value_loss
            with th.no_grad():
                log_ratio = log_prob - old
                kl_last += ((th.exp(log_ratio) - 1) - log_ratio).mean(1)
                kl_count += 1
                clip_fraction = (th.abs(ratio - 1) > clip_range).float().mean(1)
                sums += th.stack([policy_loss, value_loss, entropy_loss, clip_fraction]).detach()
                count += 1
            optimizer.zero_grad()
            loss.sum().backward()
            optimizer.step(first.max_grad_norm)
        for m in models:
            m._n_updates += 1
    means = (sums / max(count, 1)).numpy()
    kl = (kl_last / max(kl_count, 1)).numpy()
    for k, m in enumerate(models):
        b = m.rollout_buffer
        m.logger.record("train/entropy_loss", float(means[2, k]))
        m.logger.record("train/policy_gradient_loss", float(means[0, k]))
        m.logger.record("train/value_loss", float(means[1, k]))
        m.logger.record("train/approx_kl", float(kl[k]))
        m.logger.record("train/clip_fraction", float(means[3, k]))
        m.logger.record("train/loss", float(loss[k].item()))
        m.logger.record("train/explained_variance", explained_variance(b.values.flatten(), b.returns.flatten()))
        m.logger.record("train/n_updates", m._n_updates, exclude="tensorboard")
        m.logger.record("train/clip_range", clip_range)


def learn_stacked(
    models: Sequence[Any],
    total_timesteps: int,
    callbacks: Sequence[BaseCallback | None] | None = None,
    rngs: Sequence[np.random.Generator] | None = None,
    reset_num_timesteps: bool = True,
    log_interval: int = 1,
) -> Sequence[Any]:
    """SB3's ``OnPolicyAlgorithm.learn`` (MaskablePPO's, with masks) for each of ``models``
    (:func:`check_stackable`), the updates computed together (:func:`stacked_update`): each model collects
    its rollout on its own env with its own callback (``callbacks[k]``), then one update for all. Training
    stops for all when one callback stops it.
    ``rngs``: each model's minibatch generator (default: seeded by the model's seed)."""
    check_stackable(models)
    callbacks = list(callbacks) if callbacks is not None else [None] * len(models)
    if len(callbacks) != len(models):
        raise ValueError(f"{len(callbacks)} callbacks for {len(models)} models")
    if rngs is None:
        rngs = [np.random.default_rng(m.seed) for m in models]
    prepared = []
    totals = []
    for m, cb in zip(models, callbacks):
        total, callback = m._setup_learn(total_timesteps, cb, reset_num_timesteps, "PPO", False)
        callback.on_training_start(locals(), globals())
        prepared.append(callback)
        totals.append(total)
    optimizer = StackedOptimizer(models)
    iteration = 0
    while all(m.num_timesteps < t for m, t in zip(models, totals)):
        go_on = True
        for m, callback in zip(models, prepared):
            assert m.env is not None
            go_on = m.collect_rollouts(m.env, callback, m.rollout_buffer, n_rollout_steps=m.n_steps) and go_on
        if not go_on:
            break
        iteration += 1
        for m, t in zip(models, totals):
            m._update_current_progress_remaining(m.num_timesteps, t)
            if log_interval is not None and iteration % log_interval == 0:
                m.dump_logs(iteration)
        stacked_update(models, rngs, optimizer)
    for callback in prepared:
        callback.on_training_end()
    return models
