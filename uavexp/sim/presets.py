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
    >>> setting("map_free")
    Setting(selector='reach', world={'observation': 'lookahead', 'near_field_m': 30.0})
"""

from __future__ import annotations

import copy
import functools
import re
from dataclasses import dataclass, field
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


#: The group of information settings: what the policy's observation and the charge decision read.
SETTING_GROUP = "setting"
#: The fields of the world group a setting may set (the observation and its near-field scale).
SETTING_WORLD_FIELDS = ("observation", "near_field_m")


@dataclass(frozen=True)
class Setting:
    """An information setting (``conf/setting/<name>.yaml``): a selector preset and world fields over any world.

    The file is a Hydra config of package ``_global_``: its defaults list names the selector
    (``override /selector: NAME``), its ``world`` mapping the observation fields. ``uavexp-train setting=NAME``
    composes it; ``make_config(setting=NAME)`` and ``gym.make(..., setting=NAME)`` apply the same values.
    """

    selector: str
    world: dict[str, Any] = field(default_factory=dict)


def setting(name: str) -> Setting:
    """The information setting ``name``; ValueError names the valid ones, or what the file holds that it may not."""
    return copy.deepcopy(_setting(name))


@functools.cache
def _setting(name: str) -> Setting:
    valid = names(SETTING_GROUP)
    if not isinstance(name, str) or name not in valid:
        raise ValueError(f"invalid setting={name!r}: valid settings are {', '.join(valid) or 'none'}")
    where = f"conf/{SETTING_GROUP}/{name}.yaml"
    data = yaml.load((resources.files(CONFIG_PACKAGE) / SETTING_GROUP / f"{name}.yaml").read_text(), Loader=_Loader)
    expected = f"a defaults list of one 'override /selector: NAME' and a world mapping of {SETTING_WORLD_FIELDS}"
    if not isinstance(data, dict) or set(data) != {"defaults", "world"}:
        raise ValueError(f"invalid setting={name!r}: {where} must hold {expected}")
    defaults, world = data["defaults"], data["world"]
    if (
        not isinstance(defaults, list)
        or len(defaults) != 1
        or not isinstance(defaults[0], dict)
        or list(defaults[0]) != ["override /selector"]
        or not isinstance(world, dict)
        or not set(world) <= set(SETTING_WORLD_FIELDS)
    ):
        raise ValueError(f"invalid setting={name!r}: {where} must hold {expected}")
    selector = defaults[0]["override /selector"]
    load("selector", selector)  # a valid preset, or the error names the valid ones
    return Setting(selector=selector, world=world)
