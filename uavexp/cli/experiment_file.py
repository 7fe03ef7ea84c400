"""Hydra experiment files written from command-line overrides: how ``uavexp-tune`` hands on its best config.

The file ``<out>/experiment/<name>.yaml`` (``# @package _global_``) says what the overrides say, so that
``uavexp-train --config-dir <out> +experiment=<name>`` composes the same config.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

from omegaconf import OmegaConf

from uavexp.cli.compose import CONFIG_MODULE, parse_overrides
from uavexp.config import GROUPS


def _search_dirs(overrides: Sequence[str]) -> list[Path]:
    """The directories of ``hydra.searchpath=[...]`` among ``overrides`` (``--config-dir`` becomes one)."""
    dirs: list[Path] = []
    for o in parse_overrides(overrides):
        if o.key_or_group == "hydra.searchpath" and isinstance(value := o.value(), list):
            dirs += [Path(str(d).removeprefix("file://")) for d in value if not str(d).startswith("pkg://")]
    return dirs


def write_experiment(
    out_dir: Path, overrides: Sequence[str], header: str, leave_out: Sequence[str] = (), name: str = "tuned"
) -> Path:
    """Write ``out_dir/experiment/<name>.yaml``: an experiment file (``# @package _global_``) of ``overrides``.

    Included experiments (``+experiment=X``) come first in the defaults list, then group choices
    (``reward=shaped``), then the values. An experiment found only on a ``hydra.searchpath`` directory is copied
    beside the file, so that ``--config-dir out_dir`` finds it. Overrides of the top-level keys ``leave_out``
    (and of ``hydra``) are left out, and an included experiment's sweep (``hydra.sweeper.params``) is cleared.
    ValueError for what the file cannot say (a deletion ``~key``).

    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> overrides = ["reward=shaped", "train.timesteps=1000", "seed=50", "algo.kwargs.gamma=0.98"]
    >>> print(write_experiment(out, overrides, "#", leave_out=["seed"]).read_text())
    # @package _global_
    #
    defaults:
      - override /reward: shaped
      - _self_
    train:
      timesteps: 1000
    algo:
      kwargs:
        gamma: 0.98
    <BLANKLINE>
    """
    includes, groups, values = [], [], OmegaConf.create({})
    for o in parse_overrides(overrides):
        key = o.key_or_group
        if key.split(".")[0].split("/")[0] in (*leave_out, "hydra"):
            continue
        if o.is_delete():
            raise ValueError(f"invalid override {o.input_line!r}: the best config cannot delete a key; set a value")
        if o.package:
            raise ValueError(f"invalid override {o.input_line!r}: a package (@...) is not carried into the best config")
        if key == "experiment":
            includes.append(str(o.value()))
        elif key in GROUPS:
            groups.append(f"  - override /{key}: {o.value()}")
        else:
            OmegaConf.update(values, key, o.value(), force_add=True)
    target = out_dir / "experiment" / f"{name}.yaml"
    target.parent.mkdir(parents=True, exist_ok=True)
    shipped = resources.files(CONFIG_MODULE).joinpath("experiment")
    for included in includes:
        if not shipped.joinpath(f"{included}.yaml").is_file():
            found = [d / "experiment" / f"{included}.yaml" for d in _search_dirs(overrides)]
            for path in found:
                if path.is_file() and path.resolve() != (target.parent / f"{included}.yaml").resolve():
                    shutil.copyfile(path, target.parent / f"{included}.yaml")
                    break
    if includes:
        OmegaConf.update(values, "hydra.sweeper.params", None, force_add=True)
    body = OmegaConf.to_yaml(values) if len(values) else ""
    lines = ["# @package _global_", header, "defaults:"]
    lines += [f"  - /experiment/{included}" for included in includes] + groups + ["  - _self_"]
    tmp = target.with_suffix(".yaml.tmp")
    tmp.write_text("\n".join(lines) + "\n" + body)
    tmp.replace(target)
    return target
