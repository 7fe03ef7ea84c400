"""The Targets table of BENCHMARKS.md is written by the benchmarks: every status is computed, none hand-written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from uavexp.bench import main, targets

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "BENCHMARKS.md"


def test_the_committed_table_is_what_the_code_makes_of_its_measurements():
    text = BENCHMARKS.read_text(encoding="utf-8")
    measured = targets.read(text)
    table = text[text.index(targets.BEGIN) : text.index(targets.END) + len(targets.END)]
    assert table == targets.render(measured), "edit BENCHMARKS.md's Targets table only with `uavexp-bench --record`"
    rows = [line for line in table.splitlines() if line.startswith("| ") and " | status | " not in line]
    assert len(rows) == len(targets.TARGETS)  # every target has its row, measured or not


def test_no_other_line_of_benchmarks_md_claims_where_a_target_stands_today():
    """The history below the table says "met" only of its own measurement; the table's heading says so."""
    text = BENCHMARKS.read_text(encoding="utf-8")
    head = text[: text.index("## Targets")]
    assert "only" in head and "there" in head and "the benchmarks write it" in head


@pytest.mark.parametrize(
    ("key", "value", "status"),
    [
        ("guided_env", 0.5, "met"),
        ("guided_env", 0.49, "not met"),
        ("protocol", 10.0, "met"),
        ("protocol", 10.1, "not met"),
    ],
)
def test_a_status_comes_from_the_bound(key, value, status):
    assert targets.TARGETS[key].status(value) == status
    assert targets.TARGETS[key].status(None) == "not measured"


def test_recording_writes_one_row_and_keeps_the_others(tmp_path):
    doc = tmp_path / "B.md"
    doc.write_text(f"# head\n\n{targets.render({})}\n\n## history\n", encoding="utf-8")
    targets.record(doc, {"protocol": 12.5})
    targets.record(doc, {"batched_env": 31.0})
    got = targets.read(doc.read_text(encoding="utf-8"))
    assert {k: m.value for k, m in got.items()} == {"protocol": 12.5, "batched_env": 31.0}
    text = doc.read_text(encoding="utf-8")
    assert text.startswith("# head\n\n") and text.endswith("\n\n## history\n")
    row = next(line for line in text.splitlines() if line.startswith("| the shipped policy"))
    assert "| not met | 12.5 s" in row and re.search(r"\| \d{4}-\d\d-\d\d \|", row)
    with pytest.raises(ValueError, match="unknown targets"):
        targets.record(doc, {"nope": 1.0})
    with pytest.raises(ValueError, match="no Targets table"):
        targets.read("# nothing here")


def test_the_env_benchmark_records_its_measured_ratio(tmp_path, capsys):
    doc = tmp_path / "B.md"
    doc.write_text(targets.render({}) + "\n", encoding="utf-8")
    argv = ["env", "--obstacles", "10", "--seconds", "0.02", "--repeats", "1", "--record", "--targets-file", str(doc)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| 10 |"))
    printed = float(row.rstrip(" |").split("|")[-1].strip().rstrip("x"))  # batched / sync, as the table prints it
    recorded = targets.read(doc.read_text(encoding="utf-8"))["batched_env"].value
    assert abs(recorded - printed) < 0.05 and f"target: {targets.TARGETS['batched_env'].text}" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["env", "--record", "--obstacles", "5"],
        ["env", "--record", "--num-envs", "8"],
        ["env", "--record", "--recipe"],
        ["env", "--observations", "guided", "lookahead", "--record"],
        ["env", "--observations", "sonar"],
        ["train", "--record"],
        ["train", "--record", "--torch-threads", "2", "train.n_envs=8"],
        ["protocol", "--record", "eval.episodes=10"],
        ["time-to-target", "--record", "--seeds", "0"],
    ],
)
def test_record_refuses_what_is_not_the_target_s_case(argv, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        main([*argv, "--targets-file", str(tmp_path / "B.md")])
    assert e.value.code == 2
    assert not (tmp_path / "B.md").exists()
