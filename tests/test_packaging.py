"""A non-editable install must carry conf/ and experiments/ (as uavexp.conf)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_ships_configs_and_experiments(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # A folder that ships data but is not a listed package: setuptools warns that later releases drop it.
    assert "absent from the `packages` configuration" not in proc.stdout + proc.stderr, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("uavexp-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {
        "uavexp/conf/config.yaml",
        "uavexp/conf/world/urban5.yaml",
        "uavexp/conf/reward/paper.yaml",
        "uavexp/conf/experiment/paper_table2.yaml",
        "uavexp/conf/experiment/reward_ablation.yaml",
        "uavexp/conf/hydra/launcher/ray.yaml",
        "uavexp/conf/hydra/launcher/submitit_slurm.yaml",
        "uavexp/conf/resources/default.yaml",
        "uavexp/conf/tune/ppo.yaml",
        "uavexp/zoo/ppo.yml",
        "uavexp/policies/default.zip",
        "uavexp/policies/default.yaml",
        "uavexp/policies/default.json",
    }
    # Every module of the source tree and every config file, so that a package or a folder of conf/ left out of
    # pyproject.toml's list fails here.
    expected |= {str(p.relative_to(ROOT)) for p in (ROOT / "uavexp").rglob("*.py")}
    conf = [p for p in (ROOT / "conf").rglob("*.yaml") if "experiment" not in p.relative_to(ROOT / "conf").parts]
    studies = [*(ROOT / "experiments").glob("*.yaml"), *(ROOT / "experiments").glob("*.md")]
    expected |= {f"uavexp/conf/{p.relative_to(ROOT / 'conf')}" for p in conf}
    expected |= {f"uavexp/conf/experiment/{p.name}" for p in studies}
    assert expected <= names, sorted(expected - names)
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    for script in ("uavexp-train", "uavexp-eval", "uavexp-report", "uavexp-bench", "uavexp-tune"):
        assert script in text
