"""Composing configs with Hydra, and checking a command line before anything runs.

The schemas of :mod:`uavexp.config` are registered in Hydra's ConfigStore as
``base_config`` (the main config ``conf/config.yaml`` starts from it), so an
unknown key or a wrong type fails at composition. :func:`check_command_line`
composes and type-checks every job of a command line (each combination of a
``-m`` sweep) and exits with status 2 and one line naming the key on the first
error, before any run is created.

Example:
    >>> cfg = compose_typed(["world=urban10", "reward=paper"])
    >>> cfg.world.n_obstacles, sorted(cfg.reward.terms)
    (10, ['collision', 'distance', 'proximity'])
    >>> expand_sweep(["seed=0,1", "reward=paper"])
    [['seed=0', 'reward=paper'], ['seed=1', 'reward=paper']]
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn, cast

import hydra
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import IntervalSweep, Override
from hydra.core.plugins import Plugins
from hydra.errors import OverrideParseException
from omegaconf import DictConfig, OmegaConf

from uavexp import tracking
from uavexp.config import ExperimentConfig, schema, to_typed

#: The package whose data holds the config groups (``conf/`` of the source tree).
CONFIG_MODULE = "uavexp.conf"
CONFIG_NAME = "config"
#: The launcher plugins whose configs ``conf/hydra/launcher/<name>.yaml`` replace (adding per-job ``resources``),
#: and the distribution that provides each.
LAUNCHER_PLUGINS = {
    "ray": "hydra-ray-launcher",
    "submitit_local": "hydra-submitit-launcher",
    "submitit_slurm": "hydra-submitit-launcher",
}
_VALUE_FLAGS = {"--cfg", "-c", "--config-name", "-cn", "--config-path", "-cp", "--config-dir", "-cd", "--package", "-p"}
_NO_CHECK_FLAGS = {"--help", "-h", "--hydra-help", "--info", "-i", "--shell-completion", "-sc", "--version"}
_MAX_CHECKED_JOBS = 256


def register_configs() -> None:
    """Register the schema ``base_config`` that the main config starts from, and the launcher plugins' schemas.

    The project's ``hydra/launcher=ray`` (and ``submitit_*``) files take the place of the plugins' configs of
    that name and extend the plugin's schema, moved here from ``<name>`` to ``_<name>``: Hydra would otherwise
    match a file to the stored config of the same name (deprecated automatic schema matching) and fail to merge.
    Without the plugin (the ``distributed`` extra) nothing is moved, and the file names a missing ``_<name>``.
    """
    store = ConfigStore.instance()
    store.store(name="base_config", node=schema(ExperimentConfig))
    # Hydra's plugin discovery executes the plugins' modules (again), storing their configs: let it run first.
    Plugins.instance()
    launchers = store.repo.get("hydra", {}).get("launcher", {})
    for name in LAUNCHER_PLUGINS:
        entry = launchers.pop(f"{name}.yaml", None)
        if entry is not None:
            store.store(group="hydra/launcher", name=f"_{name}", node=entry.node, provider=entry.provider)


def plugin_installed(dist: str) -> bool:
    """Whether the Hydra plugin of distribution ``dist`` (e.g. ``hydra-ray-launcher``) is installed."""
    return importlib.util.find_spec(f"hydra_plugins.{dist.replace('-', '_')}") is not None


def one_line(exc: BaseException) -> str:
    """An exception (and its cause) as one line, without Hydra's hint about stack traces."""
    parts = [str(exc)]
    if exc.__cause__ is not None and str(exc.__cause__) not in parts[0]:
        parts.append(str(exc.__cause__))
    text = " ".join(line.strip() for p in parts for line in p.splitlines() if line.strip())
    return text.replace("Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.", "").strip()


def die(prog: str, message: str, code: int = 2) -> NoReturn:
    """Print ``prog: error: message`` to stderr and exit with ``code``."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(code)


def split_argv(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Hydra flags and overrides of a command line."""
    flags, overrides = [], []
    it = iter(argv)
    for arg in it:
        if arg.startswith("-"):
            flags.append(arg)
            if arg in _VALUE_FLAGS:
                flags.append(next(it, ""))
        else:
            overrides.append(arg)
    return flags, overrides


def parse_overrides(overrides: Sequence[str]) -> list[Override]:
    """Hydra's parse of command-line overrides (OverrideParseException names a bad one)."""
    return OverridesParser.create().parse_overrides(list(overrides))


def expand_sweep(overrides: list[str]) -> list[list[str]]:
    """The jobs of a sweep: the cartesian product of its comma-separated overrides."""
    lists = []
    for o in parse_overrides(overrides):
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():  # interval(a,b): a sweeper's (e.g. Optuna's) to sample; checked at a
                # Override.value() is typed as every kind's value; a sweep that is not discrete is an interval.
                start = cast(IntervalSweep, o.value()).start
                assert start is not None  # interval(a,b) has both bounds
                lists.append([f"{key}={int(start) if float(start).is_integer() else start}"])
                continue
            lists.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            lists.append([f"{key}={o.get_value_element_as_str()}"])
    return [list(job) for job in itertools.islice(itertools.product(*lists), _MAX_CHECKED_JOBS)]


def _search_path(flags: list[str]) -> list[str]:
    """``--config-dir DIR`` as the override that puts DIR on the search path, as Hydra's own run does."""
    dirs = [v for f, v in itertools.pairwise(flags) if f in ("--config-dir", "-cd")]
    dirs += [f.split("=", 1)[1] for f in flags if f.startswith("--config-dir=")]
    if not dirs or not dirs[-1]:
        return []
    path = os.path.abspath(dirs[-1]).replace("\\", "\\\\").replace("'", "\\'")
    return [f"hydra.searchpath=['file://{path}']"]


def compose(config_name: str, overrides: list[str], return_hydra_config: bool = False) -> DictConfig:
    """Compose a config with Hydra's compose API (also for notebooks and tests)."""
    GlobalHydra.instance().clear()
    with hydra.initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3"):
        return hydra.compose(config_name=config_name, overrides=overrides, return_hydra_config=return_hydra_config)


def compose_checked(overrides: Sequence[str], return_hydra_config: bool = False) -> DictConfig:
    """The main config composed with ``overrides`` and checked; ValueError in one line naming a bad key."""
    try:
        full = compose(CONFIG_NAME, list(overrides), return_hydra_config=return_hydra_config)
        to_typed(full)
    except Exception as e:  # composition, parse and validation errors of every kind
        raise ValueError(one_line(e)) from e
    finally:
        GlobalHydra.instance().clear()
    return full


def compose_typed(overrides: Sequence[str] = ()) -> ExperimentConfig:
    """The main config composed with ``overrides``, as the checked dataclasses; ValueError names a bad key."""
    return to_typed(compose_checked(overrides))


def _check_launcher(prog: str, overrides: list[str]) -> None:
    """``hydra/launcher=ray`` (or ``submitit_*``) without its plugin: say which extra installs it."""
    for o in overrides:
        key, _, value = o.lstrip("+").partition("=")
        dist = LAUNCHER_PLUGINS.get(value) if key == "hydra/launcher" else None
        if dist is not None and not plugin_installed(dist):
            die(prog, f"invalid {key}={value}: needs {dist}; install it with: pip install -e '.[distributed]'")


def check_command_line(prog: str, config_name: str, argv: Sequence[str]) -> None:
    """Compose and type-check every job of the command line; exit 2 with one line on the first error."""
    flags, overrides = split_argv(argv)
    if any(f in _NO_CHECK_FLAGS for f in flags):
        return
    multirun = "-m" in flags or "--multirun" in flags
    _check_launcher(prog, overrides)
    overrides = [o for o in overrides if not o.lstrip("+~").startswith("hydra")]
    try:
        jobs = expand_sweep(overrides) if multirun else [overrides]
        for job in jobs:
            tracking.check_uri(to_typed(compose(config_name, [*job, *_search_path(flags)])).tracking.uri)
    except Exception as e:  # composition, parse and validation errors of every kind
        message = one_line(e)
        if isinstance(e, OverrideParseException) and e.override not in message:  # Hydra names it only sometimes
            message = f"invalid override {e.override!r}: {message}"
        die(prog, message)
    finally:
        GlobalHydra.instance().clear()


def to_yaml(node: Any) -> str:
    """A config node as YAML, resolved, without Hydra's own ``hydra`` node."""
    plain = OmegaConf.to_container(node, resolve=True)
    assert isinstance(plain, dict)
    plain.pop("hydra", None)
    return OmegaConf.to_yaml(plain)


register_configs()
