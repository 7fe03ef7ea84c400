"""The layer rules, read from the source with ``ast``: every import counts, function-local and type-only ones too.

- MLflow only in ``uavexp.tracking``; Hydra only in ``uavexp.cli``.
- ``uavexp.sim`` imports nothing of the framework above it, nor Gymnasium, SB3, torch, Hydra, OmegaConf or MLflow.
- No import cycle among the package's modules; no module over 500 lines.
- The layers of ``[tool.importlinter]`` in pyproject.toml hold (import-linter, when installed).
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "uavexp"
MAX_LINES = 500


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(name: str) -> set[str]:
    """Every module ``name`` imports, anywhere in its source (absolute names; ``from a import b`` gives ``a.b``
    when that is a module of the package, else ``a``)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base)
    return found


def importers_of(top: str) -> set[str]:
    return {m for m in MODULES if any(i == top or i.startswith(f"{top}.") for i in imports(m))}


def test_the_rules_see_function_local_and_type_checking_imports():
    assert "uavexp.policies" in imports("uavexp")  # load_policy's function-local import
    assert "mlflow.tracking" in imports("uavexp.tracking.runs")  # under TYPE_CHECKING


def test_mlflow_is_imported_only_in_tracking():
    outside = {m for m in importers_of("mlflow") if m != "uavexp.tracking" and not m.startswith("uavexp.tracking.")}
    assert outside == set()


def test_hydra_is_imported_only_in_the_cli():
    users = importers_of("hydra") | importers_of("hydra_plugins")
    assert {m for m in users if not m.startswith("uavexp.cli")} == set()


def test_the_simulation_imports_nothing_above_it():
    banned = ("gymnasium", "stable_baselines3", "sb3_contrib", "torch", "hydra", "omegaconf", "mlflow")
    for m in (m for m in MODULES if m.startswith("uavexp.sim")):
        for i in imports(m):
            assert not i.startswith(banned), (m, i)
            assert not i.startswith("uavexp.") or i.startswith("uavexp.sim"), (m, i)


def test_no_import_cycle():
    graph = {m: {i for i in imports(m) if i in MODULES and i != m} for m in MODULES}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycle = [*path[path.index(n) :], n]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_cycle_check_finds_a_cycle(monkeypatch):
    """The check above is not vacuous: an edge back from the trainer to the CLI would be reported."""
    original = imports

    def with_back_edge(name: str) -> set[str]:
        return original(name) | ({"uavexp.cli.jobs"} if name == "uavexp.experiment.train" else set())

    monkeypatch.setattr(sys.modules[__name__], "imports", with_back_edge)
    with pytest.raises(pytest.fail.Exception, match=r"import cycle: .*uavexp\.experiment\.train.*uavexp\.cli\.jobs"):
        test_no_import_cycle()


def test_no_module_over_500_lines():
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


@pytest.mark.e2e
def test_the_layer_contracts_hold():
    """import-linter's contracts of pyproject.toml (``lint-imports``), the same that CI runs."""
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("import-linter is in the test extra: pip install -e '.[test]'")
    result = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
