"""SB3 algorithms from the ``algo`` config, and loading saved models safely.

SB3 model zips contain pickles: load them only from sources you trust.
"""

from __future__ import annotations

import inspect
import io
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.distributions import CategoricalDistribution
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel, BasePolicy
from stable_baselines3.common.vec_env import VecEnv

from uavexp.agents.categorical import categorical_terms
from uavexp.agents.registry import ALGOS, AlgoSettings, algo_class


def make_model(cfg: AlgoSettings, env: VecEnv, seed: int, device: str = "cpu", fast: bool = True) -> BaseAlgorithm:
    """A fresh SB3 model; ``cfg.kwargs`` go to its constructor (SB3 defaults otherwise); ``fast``: with
    :func:`speed_up` (the same numbers), else SB3's classes as they are."""
    kwargs: dict[str, Any] = dict(cfg.kwargs)
    model = algo_class(cfg.name)(cfg.policy, env, seed=seed, device=device, verbose=0, **kwargs)
    if fast:
        speed_up(model)
    return model


def speed_up(model: BaseAlgorithm) -> None:
    """Faster training with the same results: the rollout forward of :func:`fast_rollouts` (bit for bit), a
    recurrent policy's update of :func:`sequence_lstm` (to float rounding), and the
    optimizer's multi-tensor (``foreach``) step where the config left it unset (torch uses it on GPUs only
    by default; on the CPU its updates are the same, measured bit for bit in tests/agents/test_learned.py).
    A recurrent policy, whose update is the same to float rounding already, gets torch's fused Adam step
    instead (one kernel per tensor: 7-14 % less training time for RecurrentPPO's tuned values on the AMD
    EPYC, BENCHMARKS.md)."""
    fast_rollouts(model)
    recurrent = sequence_lstm(model)
    buffer = getattr(model, "rollout_buffer", None)
    if type(buffer) is RolloutBuffer:
        buffer.__class__ = FastRolloutBuffer
    optimizer = getattr(model.policy, "optimizer", None)
    fused = recurrent and type(optimizer).__name__ == "Adam"
    for group in getattr(optimizer, "param_groups", []):
        if "foreach" in group and group["foreach"] is None and not group.get("fused"):
            if fused:
                group["fused"] = True
            else:
                group["foreach"] = True


def load_model(
    path: str | Path,
    env: VecEnv | None = None,
    algo: str | None = None,
    device: str = "cpu",
    observation_space: Any = None,
    inference: bool = False,
) -> BaseAlgorithm:
    """Load an SB3 zip; a clear ValueError if it is missing, corrupt, or made for another observation space.

    ``env`` is attached to the model (to train on; it must have as many envs as the model had);
    ``observation_space`` is only checked against. ``inference=True`` (no ``env``): for predictions only,
    without an optimizer (building one imports ``torch._dynamo``, which is slow); such a model cannot train or be saved.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"invalid model={str(path)!r}: no such file")
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError) as e:
        raise ValueError(f"invalid model={str(path)!r}: not a readable SB3 zip ({e})") from None
    if bad is not None or "data" not in names:
        raise ValueError(f"invalid model={str(path)!r}: corrupt or not an SB3 model zip")
    candidates = [algo] if algo else list(ALGOS)
    errors = []
    for name in candidates:
        try:
            cls = algo_class(name)
            model = _load_weights(cls, path, device) if inference and env is None else cls.load(path, device=device)
            break
        except Exception as e:  # SB3 raises many kinds on a mismatched class or a damaged file
            errors.append(f"{name}: {type(e).__name__}")
    else:
        raise ValueError(
            f"invalid model={str(path)!r}: cannot be loaded as {', '.join(candidates)} ({'; '.join(errors)})"
        )
    space = observation_space if observation_space is not None else (env.observation_space if env else None)
    if space is not None and model.observation_space.shape != space.shape:
        raise ValueError(
            f"invalid model={str(path)!r}: trained for observations of shape {model.observation_space.shape}, "
            f"but the env gives {space.shape} (check world.observation)"
        )
    if env is not None:
        model.set_env(env)
        speed_up(model)
    return model


class _NoOptimizer:
    """The optimizer of a model loaded for inference: none (building a torch optimizer imports
    ``torch._dynamo``, a large part of an evaluation's start). Training or saving such a model is refused."""

    param_groups: list[dict[str, Any]] = []

    def __init__(self, params: Any, **kwargs: Any) -> None:
        del params, kwargs

    def _refuse(self, *args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("this model was loaded with inference=True: load it without to train or save it")

    step = zero_grad = state_dict = load_state_dict = _refuse


def inference_zip(model: BaseAlgorithm) -> bytes:
    """``model`` as an SB3 zip in memory with what predictions need: its saved data and its policy's weights,
    no optimizer state (a model loaded with ``inference=True`` has none). :func:`load_inference_zip` reads it
    back; the two models predict the same actions."""
    from stable_baselines3.common.save_util import save_to_zip_file

    data = model.__dict__.copy()
    excluded = set(model._excluded_save_params())
    state_dicts, torch_variables = model._get_torch_save_params()
    excluded |= {name.split(".")[0] for name in state_dicts + torch_variables}
    for name in excluded:
        data.pop(name, None)
    buffer = io.BytesIO()
    save_to_zip_file(buffer, data=data, params={"policy": model.policy.state_dict()})
    return buffer.getvalue()


def load_inference_zip(cls: type[BaseAlgorithm], data: bytes, device: str = "cpu") -> BaseAlgorithm:
    """The model of :func:`inference_zip`'s bytes, of class ``cls``, for predictions only."""
    return _load_weights(cls, io.BytesIO(data), device)


def _load_weights(cls: type[BaseAlgorithm], path: Path | io.BytesIO, device: str) -> BaseAlgorithm:
    """``cls.load(path)`` for inference: SB3's own steps (read the zip, build the model from its saved data, set
    up its networks) without an optimizer (:class:`_NoOptimizer`), then the policy's weights, matched exactly."""
    from stable_baselines3.common.save_util import load_from_zip_file

    data, params, _ = load_from_zip_file(path, device=device)
    if not data or not params or "policy" not in params:
        raise ValueError("no policy in the zip")
    policy_kwargs = dict(data.get("policy_kwargs", {}))
    policy_kwargs.pop("device", None)
    model = cls(policy=data["policy_class"], env=None, device=device, _init_setup_model=False)  # type: ignore[call-arg]
    model.__dict__.update(data)
    setup = {**policy_kwargs, "optimizer_class": _NoOptimizer, "optimizer_kwargs": {}}
    if "ortho_init" in inspect.signature(data["policy_class"].__init__).parameters:
        setup["ortho_init"] = False  # the weights are overwritten below; its QR factorizations took 1.1 s
    model.policy_kwargs = setup
    model._setup_model()
    model.policy_kwargs = policy_kwargs
    # SB3 annotates params dict[str, Tensor]; its values are state dicts (one per module).
    model.policy.load_state_dict(cast(dict[str, Any], params["policy"]), strict=True)
    return model


def _run_layers(seq: Any, x: Any) -> Any:
    """``seq(x)`` for a ``Sequential``: ``Linear``, ``Tanh`` and ``ReLU`` layers as the torch calls their
    ``forward`` makes, without the per-module call overhead; any other module (or one with hooks) is called."""
    import torch as th
    import torch.nn.functional as F
    from torch import nn

    if type(seq) is not nn.Sequential or seq._forward_hooks or seq._forward_pre_hooks:
        return seq(x)
    m: Any  # a layer, used by the attributes of its exact type (weight, bias, inplace)
    for m in seq:
        kind = type(m)
        if m._forward_hooks or m._forward_pre_hooks:
            x = m(x)
        elif kind is nn.Linear:
            x = F.linear(x, m.weight, m.bias)
        elif kind is nn.Tanh:
            x = th.tanh(x)
        elif kind is nn.ReLU and not m.inplace:
            x = th.relu(x)
        else:
            x = m(x)
    return x


def _linear(m: Any, x: Any) -> Any:
    """``m(x)`` of an ``nn.Linear`` (without hooks) as its forward's call."""
    import torch.nn.functional as F
    from torch import nn

    if type(m) is nn.Linear and not (m._forward_hooks or m._forward_pre_hooks):
        return F.linear(x, m.weight, m.bias)
    return m(x)


def _fast_features(net: Any, x: Any) -> Any:
    """The actor's features of observations ``x``, as ``get_distribution`` computes them."""
    from gymnasium import spaces
    from stable_baselines3.common.torch_layers import FlattenExtractor

    extractor, space = net.pi_features_extractor, net.observation_space
    if type(extractor) is FlattenExtractor and isinstance(space, spaces.Box) and len(space.shape) == 1:
        return x.float()  # preprocess_obs of a Box is .float(); flattening (B, D) leaves it as it is
    return BaseModel.extract_features(net, x, extractor)


def _fast_actor_ok(net: Any) -> bool:
    """Whether ``net`` is an SB3 actor-critic policy with discrete actions whose action path is SB3's own."""
    from stable_baselines3.common.torch_layers import MlpExtractor

    cls = type(net)
    return (
        isinstance(net, ActorCriticPolicy)
        and isinstance(net.action_dist, CategoricalDistribution)
        and cls.predict is BasePolicy.predict
        and cls._predict is ActorCriticPolicy._predict
        and cls.get_distribution is ActorCriticPolicy.get_distribution
        and cls._get_action_dist_from_latent is ActorCriticPolicy._get_action_dist_from_latent
        and cls.extract_features is ActorCriticPolicy.extract_features
        and type(net.mlp_extractor) is MlpExtractor
        and net.device.type == "cpu"
    )


def deterministic_actor(policy: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """The deterministic actions of an SB3 actor-critic model with discrete actions, as a plain function.

    ``actor(obs)`` for (B, obs_dim) observations returns what ``policy.predict(obs, deterministic=True)[0]``
    returns, by the same torch operations on the same weights (features, actor network, action logits, the
    normalisation and softmax of torch's categorical distribution, argmax), under ``torch.inference_mode``,
    without SB3's per-call checks, module calls and distribution objects. ``policy`` is an SB3 model or a
    shipped policy (which holds one as ``.model``); None when it is neither or when its predict could differ
    (another distribution or network, an overridden method): use ``policy.predict`` then.
    """
    import torch as th
    import torch.nn.functional as F

    model = policy if isinstance(policy, BaseAlgorithm) else getattr(policy, "model", None)
    if not isinstance(model, BaseAlgorithm) or type(model).predict is not BaseAlgorithm.predict:
        return None
    net = model.policy
    if not _fast_actor_ok(net):
        return None
    assert isinstance(net, ActorCriticPolicy)  # _fast_actor_ok checked it
    # gymnasium types Space.shape Optional (None for Dict/Tuple spaces); these (B, obs_dim) observations have one.
    shape = cast(tuple[int, ...], net.observation_space.shape)

    def actor(obs: np.ndarray) -> np.ndarray:
        if net.training:  # as predict leaves it; set_training_mode walks every module (a fifth of a small batch's step)
            net.set_training_mode(False)
        with th.inference_mode():
            x = _fast_features(net, th.as_tensor(np.asarray(obs).reshape((-1, *shape))))
            logits = _linear(net.action_net, _run_layers(net.mlp_extractor.policy_net, x))
            if th.isnan(logits).any():  # torch's Categorical refuses these: let SB3 raise its error
                return model.predict(obs, deterministic=True)[0]
            # Categorical(logits=...): normalised logits and their softmax; SB3's mode: the argmax.
            probs = F.softmax(logits - logits.logsumexp(dim=-1, keepdim=True), dim=-1)
            return th.argmax(probs, dim=1).numpy()

    return actor


class FastRolloutPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` (``MlpPolicy``) whose rollout forward (sampled actions, no gradient) makes
    the same torch calls without module and distribution overhead: the same actions (the same
    ``torch.multinomial`` draw on the same probabilities), values and log-probabilities. Every other path,
    and the rollout forward of any other configuration, is ``ActorCriticPolicy``'s. :func:`fast_rollouts`
    gives a policy this class."""

    def _logits_and_latent_vf(self, obs: Any) -> tuple[Any, Any]:
        """The action logits and the critic's latent of observations ``obs`` (shared features), as
        ``mlp_extractor`` and ``action_net`` compute them."""
        x = _fast_features(self, obs)
        latent_pi = _run_layers(self.mlp_extractor.policy_net, x)
        latent_vf = _run_layers(self.mlp_extractor.value_net, x)
        return _linear(self.action_net, latent_pi), latent_vf

    def forward(self, obs: Any, deterministic: bool = False) -> tuple[Any, Any, Any]:
        import torch as th
        import torch.nn.functional as F

        if deterministic or th.is_grad_enabled() or not self.share_features_extractor or not _fast_actor_ok(self):
            return super().forward(obs, deterministic)
        logits, latent_vf = self._logits_and_latent_vf(obs)
        if th.isnan(logits).any():  # torch's Categorical refuses these: let it raise its error
            return super().forward(obs, deterministic)
        values = _linear(self.value_net, latent_vf)
        # torch.distributions.Categorical(logits=...): normalise; sample() draws from softmax(logits).
        logits = logits - logits.logsumexp(dim=-1, keepdim=True)
        actions = th.multinomial(F.softmax(logits, dim=-1), 1, True).T.reshape(-1)
        log_prob = logits.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)
        # gymnasium types Space.shape Optional; _fast_actor_ok checked a Discrete space (shape ()).
        return actions.reshape((-1, *cast(tuple[int, ...], self.action_space.shape))), values, log_prob

    def evaluate_actions(self, obs: Any, actions: Any) -> tuple[Any, Any, Any]:
        """The update's values, log-probabilities and entropies by ``ActorCriticPolicy.evaluate_actions``'s
        torch calls in its order (so the same gradients), without module calls and the distribution object
        (whose argument checks cost as much as the small networks' arithmetic)."""
        import torch as th

        if not self.share_features_extractor or not _fast_actor_ok(self):
            return super().evaluate_actions(obs, actions)
        logits, latent_vf = self._logits_and_latent_vf(obs)
        if th.isnan(logits).any():  # torch's Categorical refuses these: let it raise its error
            return super().evaluate_actions(obs, actions)
        log_prob, entropy = categorical_terms(logits, actions)
        return _linear(self.value_net, latent_vf), log_prob, entropy


class FastRolloutBuffer(RolloutBuffer):
    """SB3's ``RolloutBuffer`` whose minibatches index torch views of the flattened rollout (made once per
    rollout) instead of indexing each numpy array and copying it into a new tensor: the same samples, for
    the same permutation. :func:`speed_up` gives a model's buffer this class."""

    _views: tuple[Any, ...] | None = None

    def reset(self) -> None:
        super().reset()
        self._views = None

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> Any:
        import torch as th
        from stable_baselines3.common.type_aliases import RolloutBufferSamples

        if env is not None or not self.generator_ready or self.device.type != "cpu":
            return super()._get_samples(batch_inds, env)
        if self._views is None:  # the arrays get() flattened for this rollout
            arrays: tuple[np.ndarray, ...] = (
                self.observations,
                self.actions.astype(np.float32, copy=False),
                self.values,
                self.log_probs,
            )
            arrays += (self.advantages, self.returns)
            self._views = tuple(th.as_tensor(a if i < 2 else a.reshape(-1)) for i, a in enumerate(arrays))
        index = th.as_tensor(batch_inds)
        return RolloutBufferSamples(*(v[index] for v in self._views))


def fast_rollouts(model: BaseAlgorithm) -> bool:
    """Give the policy of an SB3 model :class:`FastRolloutPolicy`'s rollout forward (training unchanged, only
    faster); False (and nothing changed) unless the policy is exactly an ``ActorCriticPolicy``."""
    if type(model.policy) is not ActorCriticPolicy:
        return type(model.policy) is FastRolloutPolicy
    model.policy.__class__ = FastRolloutPolicy
    return True


def sequence_lstm(model: BaseAlgorithm) -> bool:
    """Give a RecurrentPPO model's policy and rollout buffer :mod:`uavexp.agents.recurrent`'s update (the same
    forward passes on whole sequences, no work on padding); False (nothing changed) unless the policy is
    exactly sb3-contrib's ``RecurrentActorCriticPolicy`` (``MlpLstmPolicy``)."""
    import sys

    if "sb3_contrib" not in sys.modules:  # the model is not sb3-contrib's: nothing to import for it
        return False
    from sb3_contrib.common.recurrent.buffers import RecurrentRolloutBuffer
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    from uavexp.agents.recurrent import PackedRolloutBuffer, SequenceLstmPolicy

    if type(model.policy) is not RecurrentActorCriticPolicy:
        return type(model.policy) is SequenceLstmPolicy
    model.policy.__class__ = SequenceLstmPolicy
    buffer = getattr(model, "rollout_buffer", None)
    if type(buffer) is RecurrentRolloutBuffer:
        buffer.__class__ = PackedRolloutBuffer
    return True


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Torch's intra-op threads set to ``n`` for the duration, then restored.

    Evaluation runs its per-step forward with one thread (``uavexp.experiment.evaluate``): a small network's
    forward gains little from a second thread and loses much when another process is busy on the other core.
    """
    import torch as th

    before = th.get_num_threads()
    if before != n:
        th.set_num_threads(n)
    try:
        yield
    finally:
        if th.get_num_threads() != before:
            th.set_num_threads(before)
