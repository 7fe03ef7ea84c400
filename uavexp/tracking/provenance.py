"""What a run records about where it came from: versions, machine, commit, the host and pid that run it.

Example:
    >>> flatten({"world": {"n_obstacles": 5}, "eval": {"obstacles": [0, 5]}})
    {'world.n_obstacles': '5', 'eval.obstacles': '[0, 5]'}
    >>> sorted(process_tags())
    ['uavexp.host', 'uavexp.pid']
"""

from __future__ import annotations

import json
import os
import platform
import socket
import subprocess
import sys
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

#: The distributions whose versions every run records as ``version.<name>`` tags.
PACKAGES = ("uavexp", "numpy", "gymnasium", "stable-baselines3", "torch", "hydra-core", "omegaconf", "mlflow")


def process_tags() -> dict[str, str]:
    """Who runs this run: host and pid, so a later start can tell a dead run from a live one."""
    return {"uavexp.host": socket.gethostname(), "uavexp.pid": str(os.getpid())}


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested config -> ``{"group.key": "value"}`` with stable names, for MLflow params."""
    out: dict[str, str] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, f"{name}."))
        elif isinstance(value, (list, tuple, Mapping)):
            out[name] = json.dumps(value) if isinstance(value, Mapping) else str(list(value))
        else:
            out[name] = str(value)
    return out


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5, check=True
        )
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=5)
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict[str, str]:
    found = {"python": sys.version.split()[0]}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return found


def machine() -> str:
    """The CPU model and core count, e.g. ``AMD EPYC 7B13, 2 cores`` (for comparing timings)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def provenance_tags() -> dict[str, str]:
    tags = {f"version.{k}": v for k, v in versions().items()}
    tags["uavexp.machine"] = machine()
    commit = git_commit()
    if commit:
        tags["mlflow.source.git.commit"] = commit
    return tags
