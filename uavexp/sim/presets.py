"""Named presets of the simulation's config groups, read from the YAML files that ship with the package.

The files of ``conf/<group>/<name>.yaml`` (installed as the package data
``uavexp.conf``) are the one source of every named preset: Hydra composes
them for ``uavexp-train reward=NAME``, and this module reads the same files
for ``gym.make("uavexp/UAVNav-v0", reward=NAME)`` and
:func:`uavexp.sim.config.make_config`, so both get the same values. The files
are plain mappings of a group's fields (no Hydra ``defaults`` lists or
interpolations), read with YAML 1.2's number rules as OmegaConf reads them
(``1e-3`` is a number).

Example:
    >>> names("reward")[:3]
    ('distance_only', 'paper', 'paper_bonus')
    >>> load("reward", "paper")
    {'terms': {'distance': 0.025, 'proximity': 1.0, 'collision': 100.0}}
    >>> load("world", "urban10")
    {'n_obstacles': 10}
"""

from __future__ import annotations

import copy
import functools
import re
from importlib import resources
from typing import Any

import yaml

#: The package whose data holds the config groups (``conf/`` of the source tree).
CONFIG_PACKAGE = "uavexp.conf"


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats: ``1e-3`` and ``.5`` are numbers, as OmegaConf reads them."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def names(group: str) -> tuple[str, ...]:
    """The preset names of ``group`` (the stems of ``conf/<group>/*.yaml``), sorted."""
    return _names(group)


@functools.cache
def _names(group: str) -> tuple[str, ...]:
    folder = resources.files(CONFIG_PACKAGE) / group
    if not folder.is_dir():
        return ()
    return tuple(sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml")))


def load(group: str, name: str) -> dict[str, Any]:
    """The fields that preset ``name`` of ``group`` sets, as a new dict.

    :param group: a config group of the simulation (``world``, ``energy``, ``reward``, ``selector``).
    :param name: a preset of that group, e.g. ``shaped`` for ``conf/reward/shaped.yaml``.
    :raises ValueError: naming ``group`` and the valid presets when there is no such file, or the file is not a
        plain mapping.
    """
    return copy.deepcopy(_load(group, name))


@functools.cache
def _load(group: str, name: str) -> dict[str, Any]:
    valid = names(group)
    if not isinstance(name, str) or name not in valid:
        raise ValueError(f"invalid {group}={name!r}: valid presets are {', '.join(valid) or 'none'}")
    text = (resources.files(CONFIG_PACKAGE) / group / f"{name}.yaml").read_text()
    data = yaml.load(text, Loader=_Loader) or {}
    if not isinstance(data, dict) or "defaults" in data or "${" in text:
        raise ValueError(f"invalid {group}={name!r}: conf/{group}/{name}.yaml is not a plain mapping of fields")
    return data
