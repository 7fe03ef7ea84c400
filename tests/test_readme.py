"""The README and the docs hold: links resolve, nothing points outside the repository, the commands compose.

A newcomer copies commands out of README.md: each ``uavexp-train`` / ``uavexp-eval`` line of its fenced bash
blocks is composed and type-checked as the command itself would (``uavexp.cli.check_command_line``, every job
of a ``-m`` sweep), and the two commands at the top are the ones CI runs.
"""

from __future__ import annotations

import itertools
import re
import shlex
from pathlib import Path

import pytest

from uavexp.cli import check_command_line

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"

#: The two commands of the README's top (install + main job; install + tests), byte for byte.
MAIN_JOB = "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/uavexp-train"
TESTS = (
    'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/ruff check . && .venv/bin/mypy'
    ' && .venv/bin/python -m pytest -m "slow or not slow" -n 4 --dist loadgroup'
)

#: Markdown links and images ``[text](target "title")``, reference definitions ``[id]: target`` and HTML ``src=``.
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+[\"'(][^)]*)?\)")
REFERENCE_LINK = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$", re.MULTILINE)
HTML_SRC = re.compile(r"""<(?:img|a)\b[^>]*?\b(?:src|href)=["']([^"']+)["']""", re.IGNORECASE)
FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1[^\n]*$", re.MULTILINE | re.DOTALL)
INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.DOTALL)

#: What a command line holds where the reader fills in their own value.
PLACEHOLDER = re.compile(
    r"<[^>]*>|\bPATH\b|\bLOGIN_NODE\b|\bHEAD\b|\bFILE\b|\bNAME\b|=N\b|=K\b|path/to/|\.\.\.|…|\[overrides\]"
)
#: Overrides whose value names a run or a file the reader has: dropped when it is a placeholder, the rest checked.
PLACEHOLDER_VALUE = re.compile(r"(?<!\S)(?:resume|run|model)=(?:<[^>]*>|\S*path/to/\S*)")
PROGRAMS = ("uavexp-train", "uavexp-eval")
#: Commands the documents show as errors on purpose (BENCHMARKS.md times a command-line error): they must fail.
SHOWN_AS_ERRORS = {"uavexp-train trian=3"}


def markdown_files() -> list[Path]:
    """Every Markdown document: README.md, docs/*.md, experiments/**/*.md (the studies' results and reports
    included) and BENCHMARKS.md (README first)."""
    return [README, *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "experiments").rglob("*.md")),
            ROOT / "BENCHMARKS.md"]  # fmt: skip


def prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code spans, where a bracket is code, not a link."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def link_targets(text: str) -> list[str]:
    """Every link and image target of a markdown text (code blocks and code spans left out)."""
    body = prose(text)
    return [m.group(1) for pattern in (INLINE_LINK, REFERENCE_LINK, HTML_SRC) for m in pattern.finditer(body)]


def local_path(target: str) -> str | None:
    """The file part of a relative link, or None for a web, mail or pure-anchor link."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE) or target.startswith(("#", "//")):
        return None
    return target.split("#", 1)[0].split("?", 1)[0] or None


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives the headings of a markdown text (lower case, punctuation dropped, spaces to
    hyphens, ``-1``, ``-2`` for repeats)."""
    seen: dict[str, int] = {}
    found: set[str] = set()
    for m in re.finditer(r"^ {0,3}#{1,6}[ \t]+(.+?)[ \t#]*$", FENCE.sub("", text), re.MULTILINE):
        title = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", m.group(1))  # a link in a heading: its text
        base = re.sub(r"[^\w\- ]", "", title.replace("`", "").strip().lower()).replace(" ", "-")
        n = seen.get(base, 0)
        seen[base] = n + 1
        found.add(f"{base}-{n}" if n else base)
    return found


def bash_blocks(text: str) -> list[str]:
    """The contents of the fenced ``bash`` (or ``sh``, ``shell``, ``console``) blocks of a markdown text."""
    fence = re.compile(r"^ {0,3}(```|~~~)[ \t]*(?:bash|sh|shell|console)\b[^\n]*\n(.*?)^ {0,3}\1", re.M | re.S)
    return [m.group(2) for m in fence.finditer(text)]


def uavexp_commands(text: str) -> list[tuple[str, str]]:
    """(the line, the command) of every ``uavexp-train`` / ``uavexp-eval`` command in the fenced bash blocks and
    the inline code spans of a markdown text.

    A line of several commands (``a && b``) gives each; ``.venv/bin/uavexp-train`` is ``uavexp-train``.
    """
    lines = [line for block in bash_blocks(text) for line in block.replace("\\\n", " ").splitlines()]
    lines += [m.group(0).strip("`") for m in INLINE_CODE.finditer(FENCE.sub("", text))]
    found = []
    for line in lines:
        for part in re.split(r"&&|\|\||;|\|", line.replace("\n", " ")):
            words = part.split()
            if words and Path(words[0]).name in PROGRAMS:
                found.append((line.strip(), part.strip()))
    return found


def argv_of(command: str) -> tuple[str, list[str]] | None:
    """(program, arguments) of a command, placeholder values of resume/run/model dropped; None if it has other
    placeholders or names a config dir that an earlier command writes (e.g. ``uavexp-tune``'s output)."""
    command = PLACEHOLDER_VALUE.sub("", command)
    words = shlex.split(command, comments=True)
    if not words or PLACEHOLDER.search(" ".join(words)):
        return None
    prog, argv = Path(words[0]).name, words[1:]
    for flag, value in itertools.pairwise(argv):
        if flag in ("--config-dir", "-cd") and not (ROOT / value).is_dir():
            return None
    return prog, argv


# --- the scanners themselves -------------------------------------------------------------------------------------


def test_link_targets_finds_links_images_and_references_but_not_code():
    text = (
        'See [the model](docs/model.md#eq-9) and ![chart](img/c.png "title").\n'
        "[ref]: ../x.md\n"
        '<img src="docs/img/replay.gif" width="300">\n'
        "`a[0](b)` and [web](https://example.org) [here](#top)\n"
        "```python\nx = d[k](y)\n```\n"
    )
    targets = link_targets(text)
    assert targets == ["docs/model.md#eq-9", "img/c.png", "https://example.org", "#top", "../x.md",
                       "docs/img/replay.gif"]  # fmt: skip
    assert [local_path(t) for t in targets] == ["docs/model.md", "img/c.png", None, None, "../x.md",
                                                "docs/img/replay.gif"]  # fmt: skip


def test_uavexp_commands_splits_lines_and_drops_placeholders():
    text = (
        "```bash\n"
        "python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/uavexp-train\n"
        "uavexp-train -m seed=0,1 world=urban10   # a comment\n"
        "uavexp-eval run=<run id>\n"
        "uavexp-eval model=path/to/model.zip eval.episodes=200\n"
        "uavexp-train tracking.uri=http://LOGIN_NODE:5000\n"
        "```\n"
        "```python\nuavexp-train not=bash\n```\n"
    )
    commands = [c for _, c in uavexp_commands(text)]
    assert commands == [
        ".venv/bin/uavexp-train",
        "uavexp-train -m seed=0,1 world=urban10   # a comment",
        "uavexp-eval run=<run id>",
        "uavexp-eval model=path/to/model.zip eval.episodes=200",
        "uavexp-train tracking.uri=http://LOGIN_NODE:5000",
    ]
    assert [argv_of(c) for c in commands] == [
        ("uavexp-train", []),
        ("uavexp-train", ["-m", "seed=0,1", "world=urban10"]),
        ("uavexp-eval", []),
        ("uavexp-eval", ["eval.episodes=200"]),
        None,
    ]


def test_check_command_line_rejects_a_bad_override():
    """What the README test relies on: a bad key of any job exits with status 2."""
    with pytest.raises(SystemExit) as e:
        check_command_line("uavexp-train", "config", ["-m", "seed=0,1", "wrold=urban10"])
    assert e.value.code == 2


# --- the documents -----------------------------------------------------------------------------------------------


def test_every_relative_link_and_image_in_readme_and_docs_resolves():
    bad, checked = [], 0
    for doc in markdown_files():
        for target in link_targets(doc.read_text(encoding="utf-8")):
            path = local_path(target)
            if path is None:
                continue
            checked += 1
            resolved = (doc.parent / path).resolve()
            if not resolved.exists() or not resolved.is_relative_to(ROOT):
                bad.append(f"{doc.relative_to(ROOT)}: {target}")
    assert checked > 5, "no relative link found: the scanner looks in the wrong place"
    assert not bad, "links to files that are not in the repository:\n" + "\n".join(bad)


def test_anchors_follow_github():
    text = (
        "# uavexp\n## The environment and the model\n### Results, and known limitations\n## A `-m` sweep\n"
        "## Notes\n## Notes\n```\n# not a heading\n```\n"
    )
    assert anchors(text) == {"uavexp", "the-environment-and-the-model", "results-and-known-limitations",
                             "a--m-sweep", "notes", "notes-1"}  # fmt: skip


def test_every_link_into_a_markdown_file_names_one_of_its_headings():
    """A link to a README section that moved (to docs/environment.md, docs/scaling_out.md) fails here."""
    bad = []
    for doc in markdown_files():
        for target in link_targets(doc.read_text(encoding="utf-8")):
            path, _, fragment = target.partition("#")
            if not fragment or re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):
                continue
            linked = (doc.parent / path).resolve() if path else doc
            if (
                linked.suffix == ".md"
                and linked.is_file()
                and fragment.lower() not in anchors(linked.read_text(encoding="utf-8"))
            ):
                bad.append(f"{doc.relative_to(ROOT)}: {target}")
    assert not bad, "links to headings that do not exist:\n" + "\n".join(bad)


def test_readme_images_are_committed_pictures():
    images = [local_path(m.group(1)) for m in INLINE_LINK.finditer(prose(README.read_text(encoding="utf-8")))
              if m.group(0).startswith("!")]  # fmt: skip
    images += [local_path(t) for t in HTML_SRC.findall(prose(README.read_text(encoding="utf-8")))]
    local = [p for p in images if p is not None]
    assert any(p.endswith(".gif") for p in local), "README.md shows no replay GIF from the repository"
    assert any(p.endswith(".png") for p in local), "README.md shows no chart from the repository"
    for p in local:
        assert (ROOT / p).stat().st_size < 2_000_000, f"{p}: keep the README's pictures small"


def test_no_document_refers_outside_the_repository():
    bad = [
        f"{doc.relative_to(ROOT)}:{n}: {line.strip()}"
        for doc in markdown_files()
        for n, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1)
        if "../shared" in line or "NOTES.md" in line
    ]
    assert not bad, "references outside the repository:\n" + "\n".join(bad)


def check_commands(doc: Path, seen: set[str] | None = None) -> tuple[int, list[str]]:
    """How many ``uavexp-train`` / ``uavexp-eval`` commands of ``doc``'s bash blocks and code spans were checked,
    and those that do not compose (``check_command_line`` prints why to stderr); commands in ``seen`` (checked
    already, in another document) are skipped, and the checked ones added to it."""
    checked, bad = 0, []
    seen = set() if seen is None else seen
    for line, command in uavexp_commands(doc.read_text(encoding="utf-8")):
        parsed = argv_of(command)
        if parsed is None or command in seen:
            continue
        seen.add(command)
        prog, argv = parsed
        try:
            check_command_line(prog, "config", argv)
            if command in SHOWN_AS_ERRORS:
                bad.append(f"{doc.relative_to(ROOT)}: {line}  (shown as an error, but it composes)")
        except SystemExit as e:
            if command not in SHOWN_AS_ERRORS or e.code != 2:
                bad.append(f"{doc.relative_to(ROOT)}: {line}  (exit {e.code})")
        checked += 1
    return checked, bad


def test_every_uavexp_command_in_the_readme_composes():
    checked, bad = check_commands(README)
    assert checked >= 6, f"only {checked} README commands checked: the scanner misses them"
    assert not bad, "README commands that do not compose (the error is printed above):\n" + "\n".join(bad)


@pytest.mark.e2e
def test_every_uavexp_command_in_the_docs_composes():
    """Every document but the README (its own test is in the fast tier): docs/scaling_out.md's sweeps (Ray,
    submitit) included, which the test extra's launchers compose; every job of each sweep (the benchmark's
    hundreds) is composed, so this runs with the e2e tests."""
    seen: set[str] = set()
    bad = [b for doc in markdown_files()[1:] for b in check_commands(doc, seen)[1]]
    assert not bad, "docs commands that do not compose (the error is printed above):\n" + "\n".join(bad)


def test_the_two_commands_are_in_the_readme_and_ci_runs_the_test_command():
    readme = README.read_text(encoding="utf-8")
    blocks = [line.strip() for block in bash_blocks(readme) for line in block.splitlines()]
    assert MAIN_JOB in blocks, "README.md: the install + main job command changed"
    assert TESTS in blocks, "README.md: the install + tests command changed"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    test_command = TESTS.split(" && ", 1)[1]  # CI makes its venv (and upgrades pip) on lines of their own
    assert "python3 -m venv .venv" in ci
    assert any(line.strip() == test_command for line in ci.splitlines()), ".ci/run must run the README's tests"


def test_the_readme_s_group_table_lists_every_preset_of_conf():
    """Every ``conf/<group>/<name>.yaml`` (the studies of ``conf/experiment`` included) is an option in the
    README's table of config groups, and the table names no group that conf/ lacks."""
    text = README.read_text(encoding="utf-8")
    table = text[text.index("## The config groups") :].split("\n\n")[1]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = set(re.findall(r"`([^`]+)`", cells[1]))
    groups = {d.name: {p.stem for p in d.glob("*.yaml")} for d in sorted((ROOT / "conf").iterdir()) if d.is_dir()}
    groups = {g: names for g, names in groups.items() if names}
    assert set(rows) == set(groups), (sorted(rows), sorted(groups))
    missing = {g: sorted(names - rows[g]) for g, names in groups.items() if names - rows[g]}
    assert not missing, f"presets missing from the README's group table: {missing}"


def test_the_readme_s_mypy_output_counts_the_package_s_source_files():
    """mypy checks every module of uavexp/ (``[tool.mypy] packages``): the README quotes its count."""
    count = len(list((ROOT / "uavexp").rglob("*.py")))
    assert f"Success: no issues found in {count} source files" in README.read_text(encoding="utf-8")
