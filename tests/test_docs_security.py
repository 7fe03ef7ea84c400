"""Security of the docs and scripts: every server they tell people to start binds 127.0.0.1; pickles are warned of."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: A command that starts a server (case-sensitive: "the MLflow UI" in prose is not a command).
SERVER = re.compile(
    r"\bmlflow\s+(?:server|ui|models\s+serve|gateway\s+start|deployments\s+start-server)\b"
    r"|\bray\s+start\b"
    r"|\btensorboard\s+-"
    r"|\bjupyter(?:-|\s+)(?:notebook|lab|server)\b"
    r"|\bhttp\.server\b"
    r"|\b(?:uvicorn|gunicorn|optuna-dashboard)\s+\S"
    r"|\bstreamlit\s+run\b"
)
#: The binding to loopback: ``--host 127.0.0.1`` (or the flag a tool uses for it).
LOOPBACK = re.compile(r"(?:--host|-h|--bind|-b|--ip|--node-ip-address)(?:\s+|=)['\"]?127\.0\.0\.1\b")
#: Anything that would open the server to the network.
EXPOSED = re.compile(r"0\.0\.0\.0|--bind_all|--host(?:\s+|=)(?!['\"]?127\.0\.0\.1\b)")


def documents() -> list[Path]:
    """The docs and scripts: README, BENCHMARKS, docs/, experiments/, conf/, .ci/, scripts/, the package's sources."""
    found: set[Path] = set()
    for pattern in ("*.md", "docs/**/*", "experiments/**/*", "conf/**/*.yaml", ".ci/**/*", "scripts/**/*", "*.sh"):
        found |= {p.resolve() for p in ROOT.glob(pattern) if p.is_file()}
    found |= {p.resolve() for p in (ROOT / "uavexp").rglob("*.py")}
    return sorted(p for p in found if p.suffix not in (".png", ".zip", ".csv", ".json", ".pdf") and _text(p))


def _text(path: Path) -> bool:
    try:
        path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return False
    return True


def commands(text: str) -> list[tuple[int, str]]:
    """(line number, the whole command) of every server command in ``text``.

    A command in a fenced code block or plain text runs to the end of its line
    (and on over lines that end in a backslash); in an inline code span it
    runs to the closing backtick, over a line break too.
    """
    lines = text.split("\n")
    fenced = []  # for each line: inside a ``` block
    inside = False
    for line in lines:
        if line.lstrip().startswith(("```", "~~~")):
            inside = not inside
            fenced.append(False)
        else:
            fenced.append(inside)
    starts = [0]
    for line in lines:
        starts.append(starts[-1] + len(line) + 1)
    out = []
    for m in SERVER.finditer(text):
        i = max(k for k, s in enumerate(starts[:-1]) if s <= m.start())
        paragraph_start = text.rfind("\n\n", 0, m.start()) + 1
        in_span = not fenced[i] and text.count("`", paragraph_start, m.start()) % 2 == 1
        if in_span:
            end = text.find("`", m.end())
            end = len(text) if end < 0 else end
        else:
            end = m.end()
            while True:
                eol = text.find("\n", end)
                if eol < 0:
                    end = len(text)
                    break
                end = eol
                if not text[:eol].rstrip().endswith("\\"):
                    break
                end = eol + 1
        out.append((i + 1, " ".join(text[m.start() : end].split())))
    return out


def violations(text: str) -> list[tuple[int, str]]:
    """The server commands of ``text`` that do not bind 127.0.0.1, or open themselves to the network."""
    return [(n, c) for n, c in commands(text) if not LOOPBACK.search(c) or EXPOSED.search(c)]


@pytest.mark.parametrize(
    "text",
    [
        "mlflow ui --port 5000",
        "Start it: `mlflow server --backend-store-uri sqlite:///x.db`.",
        "`mlflow server --port 5000\n  --host 0.0.0.0`",
        "```bash\nmlflow server \\\n  --port 5000 \\\n  --backend-store-uri sqlite:///x.db\n```\n--host 127.0.0.1",
        "# start one with: mlflow server --host 0.0.0.0 --port 5000",
        "mlflow server --host 127.0.0.1 --host 0.0.0.0",
        "mlflow server --host=localhost",
        "ray start --head",
        "tensorboard --logdir runs --bind_all",
        "python -m http.server 8000",
        "jupyter lab --no-browser",
        "`.venv/bin/mlflow ui`",
    ],
)
def test_the_scanner_catches_an_unbound_server_command(text):
    assert violations(text), text


@pytest.mark.parametrize(
    "text",
    [
        "mlflow ui --backend-store-uri sqlite:///x.db --host 127.0.0.1 --port 5000",
        "`mlflow server --port 5000\n  --host 127.0.0.1 --backend-store-uri sqlite:///x.db`",
        "```bash\nmlflow server \\\n  --host 127.0.0.1 \\\n  --port 5000\n```",
        "# An MLflow tracking server (start one with: mlflow server --host 127.0.0.1 --port 5000 ...).",
        "ray start --head --node-ip-address=127.0.0.1",
        "python -m http.server --bind 127.0.0.1 8000",
        "Review the runs in the MLflow UI, bound to 127.0.0.1.",  # prose, no command
    ],
)
def test_the_scanner_passes_a_loopback_server_command(text):
    assert violations(text) == []


def test_every_server_command_in_docs_and_scripts_binds_127_0_0_1():
    found, bad = 0, []
    for path in documents():
        text = path.read_text(encoding="utf-8")
        found += len(commands(text))
        bad += [f"{path.relative_to(ROOT)}:{n}: {c}" for n, c in violations(text)]
    assert found > 0, "no server command found: the scan looks in the wrong place"
    assert not bad, "server commands that do not bind 127.0.0.1 (add --host 127.0.0.1):\n" + "\n".join(bad)


def test_readme_warns_that_model_zips_hold_pickles_and_must_be_trusted():
    text = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    sentences = re.split(r"(?<=[.!?])\s+", text)
    warning = [
        s
        for s in sentences
        if re.search(r"\b(?:SB3|stable-baselines3|Stable-Baselines3|Stable Baselines3)\b", s)
        and re.search(r"\bzips?\b|\.zip\b", s)
        and re.search(r"\bpickles?\b", s, re.IGNORECASE)
        and re.search(r"(?<!un)trusted\b", s, re.IGNORECASE)
    ]
    assert warning, "README.md must warn: SB3 model zips contain pickles; load them only from trusted sources"
