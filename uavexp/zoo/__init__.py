"""RL Zoo as a client: hyperparameter files for ``python -m rl_zoo3.train``, shipped with the package.

The env is used unmodified: RL Zoo imports ``uavexp`` (``--gym-packages``),
which registers ``uavexp/UAVNav-v0``, and builds it with the file's
``env_kwargs``. See docs/rl_zoo.md.

Example:
    >>> from uavexp.zoo import hyperparams_path
    >>> path = hyperparams_path("ppo")
    >>> path.name, path.is_file()
    ('ppo.yml', True)
"""

from __future__ import annotations

from pathlib import Path

from uavexp.agents import registry

__all__ = ["ALGOS", "hyperparams_path"]

HERE = Path(__file__).resolve().parent
#: The registered algorithms (:mod:`uavexp.agents.registry`) with a hyperparameter file here.
ALGOS = tuple(name for name in registry.names() if (HERE / f"{name}.yml").is_file())


def hyperparams_path(algo: str = "ppo") -> Path:
    """The hyperparameter file of ``algo`` for RL Zoo's ``-conf`` (``--conf-file``)."""
    if algo not in ALGOS:
        raise ValueError(f"invalid algo={algo!r}: valid values are {', '.join(ALGOS)}")
    return HERE / f"{algo}.yml"
