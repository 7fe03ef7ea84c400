"""The algorithm registry: each ``algo.name`` and the SB3 (or sb3-contrib) class, policies and defaults it stands for.

Config validation (:class:`uavexp.config.AlgoConfig`), model creation and
loading (:mod:`uavexp.agents.learned`), the RL Zoo files (:mod:`uavexp.zoo`)
and ``uavexp-bench`` read this one table. Adding an algorithm is an entry here
and a preset ``conf/algo/<name>.yaml``. Looking an entry up imports nothing:
the class is imported when a model is made or loaded, and its constructor's
arguments are read from the installed source (a config is checked without
importing torch).

Example:
    >>> names()
    ('ppo', 'a2c', 'dqn', 'recurrent_ppo', 'maskable_ppo')
    >>> spec("dqn").class_name, spec("dqn").policies
    ('DQN', ('MlpPolicy',))
    >>> "n_steps" in constructor_arguments("ppo") and "buffer_size" in constructor_arguments("dqn")
    True
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from uavexp.sim.config import invalid


@dataclass(frozen=True)
class AlgoSpec:
    """One algorithm: where its class lives, the policies it takes, and what it needs from the env.

    :param name: the ``algo.name`` of the configs.
    :param module: the module of the class, e.g. ``stable_baselines3.ppo.ppo`` (its source is read for the
        constructor's arguments).
    :param class_name: the class in that module, e.g. ``PPO``.
    :param policies: the ``algo.policy`` values it accepts; the first is the default.
    :param distribution: the distribution that provides ``module`` (named in the error when it is missing).
    """

    name: str
    module: str
    class_name: str
    policies: tuple[str, ...] = ("MlpPolicy",)
    distribution: str = "stable-baselines3"

    def load_class(self) -> type[Any]:
        """The algorithm's class (imports the library and torch)."""
        try:
            module = importlib.import_module(self.module)
        except ImportError:
            raise ValueError(
                f"invalid algo.name={self.name!r}: needs {self.distribution}; "
                f"install it with pip install {self.distribution}"
            ) from None
        cls = getattr(module, self.class_name)
        assert isinstance(cls, type)
        return cls


class AlgoSettings(Protocol):
    """What making a model needs of the ``algo`` config group (:class:`uavexp.config.AlgoConfig` has it)."""

    name: str
    policy: str

    @property
    def kwargs(self) -> Mapping[str, Any]: ...  # read-only: AlgoConfig's dict field satisfies it


#: Every algorithm the configs may name, in the order listed in errors and docs.
ALGOS: dict[str, AlgoSpec] = {
    spec.name: spec
    for spec in (
        AlgoSpec("ppo", "stable_baselines3.ppo.ppo", "PPO"),
        AlgoSpec("a2c", "stable_baselines3.a2c.a2c", "A2C"),
        AlgoSpec("dqn", "stable_baselines3.dqn.dqn", "DQN"),
        AlgoSpec(
            "recurrent_ppo",
            "sb3_contrib.ppo_recurrent.ppo_recurrent",
            "RecurrentPPO",
            ("MlpLstmPolicy",),
            "sb3-contrib",
        ),
        AlgoSpec("maskable_ppo", "sb3_contrib.ppo_mask.ppo_mask", "MaskablePPO", ("MlpPolicy",), "sb3-contrib"),
    )
}

#: Arguments of every constructor that the framework sets itself (not ``algo.kwargs``).
RESERVED_ARGUMENTS = frozenset(
    {"self", "policy", "env", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"}
)


def names() -> tuple[str, ...]:
    """The registered ``algo.name`` values."""
    return tuple(ALGOS)


def spec(name: str) -> AlgoSpec:
    """The entry of ``name``; ValueError naming ``algo.name`` and the valid values otherwise."""
    if name not in ALGOS:
        invalid("algo.name", name, f"valid values are {', '.join(ALGOS)}")
    return ALGOS[name]


def algo_class(name: str) -> type[Any]:
    """The class of algorithm ``name`` (imports it)."""
    return spec(name).load_class()


@functools.cache
def constructor_arguments(name: str) -> tuple[str, ...]:
    """The constructor's argument names of algorithm ``name``, read from its installed source with ``ast``
    (nothing is imported); from the imported class when the source cannot be read that way."""
    entry = spec(name)
    top, *inner = entry.module.split(".")
    found = importlib.util.find_spec(top)  # a top-level package's location; nothing is imported
    try:
        assert found is not None and found.submodule_search_locations
        source = Path(next(iter(found.submodule_search_locations))).joinpath(*inner).with_suffix(".py")
        tree = ast.parse(source.read_text())
        node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == entry.class_name)
        init = next(f for f in node.body if isinstance(f, ast.FunctionDef) and f.name == "__init__")
        a = init.args
        if a.vararg is None and a.kwarg is None:
            return tuple(x.arg for x in [*a.posonlyargs, *a.args, *a.kwonlyargs])
    except (AssertionError, OSError, SyntaxError, StopIteration):
        pass
    return tuple(inspect.signature(entry.load_class().__init__).parameters)


def tunable_arguments(name: str) -> list[str]:
    """The constructor arguments that ``algo.kwargs`` may set for algorithm ``name``, sorted."""
    return sorted(set(constructor_arguments(name)) - RESERVED_ARGUMENTS)
