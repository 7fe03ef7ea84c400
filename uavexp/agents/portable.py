"""A policy as a worker process receives it: a picklable description, built once per process.

An evaluation spread over worker processes (:class:`uavexp.runtime.Workers`)
sends each worker what it runs, pickled. :func:`portable` turns a policy into a
:class:`PolicyRef`: an SB3 model travels as the bytes of an SB3 zip with its
weights (:func:`uavexp.agents.learned.inference_zip`); any other policy (the
baselines) as itself, pickled. :meth:`PolicyRef.load` gives the policy; a
process builds it once and keeps it. The process that made the reference keeps
the original object, so the one-process path uses it untouched.

Example:
    >>> import pickle
    >>> from uavexp.agents import ClimbCruisePolicy
    >>> from uavexp.sim import make_config
    >>> policy = ClimbCruisePolicy(make_config())
    >>> ref = portable(policy)
    >>> ref.load() is policy, type(pickle.loads(pickle.dumps(ref)).load()).__name__
    (True, 'ClimbCruisePolicy')
"""

from __future__ import annotations

import importlib
import pickle
import uuid
from typing import Any

#: The policies this process has built or was given, by their reference's key.
_LOADED: dict[str, Any] = {}


class PolicyRef:
    """How a process gets a policy: :meth:`load` builds it the first time in a process (:meth:`build`), then
    returns the same object. Subclasses are picklable descriptions (a model's bytes, a baseline, a file)."""

    #: Whether the policy's actions draw random numbers (an evaluation then runs it in one process).
    stochastic = False

    def __init__(self) -> None:
        self.key = uuid.uuid4().hex

    def build(self) -> Any:
        """The policy, made from the description (once per process)."""
        raise NotImplementedError

    def load(self) -> Any:
        """The policy: built at the first call in this process, the same object after."""
        policy = _LOADED.get(self.key)
        if policy is None:
            policy = _LOADED[self.key] = self.build()
        return policy

    def keep(self, policy: Any) -> None:
        """``policy`` is what :meth:`load` gives in this process (the original the reference was made from)."""
        _LOADED[self.key] = policy

    def forget(self) -> None:
        """Drop this process's policy (the evaluation is over)."""
        _LOADED.pop(self.key, None)


class AsItIs(PolicyRef):
    """A policy that pickles (the heuristic, the oracle, the random policy): sent as itself."""

    def __init__(self, policy: Any) -> None:
        super().__init__()
        self.stochastic = bool(getattr(policy, "stochastic", False))
        try:
            self.data = pickle.dumps(policy)
        except Exception as e:
            raise TypeError(
                f"the policy {type(policy).__name__} cannot be sent to a worker process ({type(e).__name__}: {e});"
                " give an SB3 model, a policy that pickles, or one worker"
            ) from None

    def build(self) -> Any:
        return pickle.loads(self.data)


class SB3Weights(PolicyRef):
    """An SB3 model: its class and the bytes of its inference zip (:func:`uavexp.agents.learned.inference_zip`)."""

    def __init__(self, model: Any) -> None:
        from uavexp.agents.learned import inference_zip

        super().__init__()
        cls = type(model)
        self.cls = f"{cls.__module__}:{cls.__qualname__}"
        self.data = inference_zip(model)

    def build(self) -> Any:
        from uavexp.agents.learned import load_inference_zip

        module, name = self.cls.split(":")
        return load_inference_zip(getattr(importlib.import_module(module), name), self.data)


def portable(policy: Any) -> PolicyRef:
    """``policy`` as a :class:`PolicyRef` (itself if it is one); this process keeps the original."""
    if isinstance(policy, PolicyRef):
        return policy
    import sys

    base = sys.modules.get("stable_baselines3.common.base_class")
    learned = base is not None and isinstance(policy, base.BaseAlgorithm)
    ref: PolicyRef = SB3Weights(policy) if learned else AsItIs(policy)
    ref.keep(policy)
    return ref
