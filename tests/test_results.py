"""The headline numbers of README.md and experiments/RESULTS.md come from one place: the recorded runs under
experiments/results/. Each setting's completion and its interval over seeds and worlds is recomputed from
the CSVs, and both documents must quote it, as must their verdict on beating the paper."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from uavexp.report.aggregate import seeds_and_worlds
from uavexp.report.tables import PAPER_TABLE2

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
COUNTS = (0, 5, 10)


def _per_seed_rates() -> dict[str, dict[int, list[float]]]:
    """Each headline setting's per-seed completion rates on its test worlds, per obstacle count."""
    heldout = pd.read_csv(RESULTS / "map_aware" / "heldout_runs.csv")
    guided = heldout[(heldout["method"] == "world.observation=guided") & (heldout["eval_seed"] == 7_000_000)]
    inputs = pd.read_csv(RESULTS / "paper_inputs" / "runs.csv")
    reach = inputs[(inputs["policy"] == "reach") & inputs["split"].str.startswith("test (5,000,000")]
    literal = pd.read_csv(RESULTS / "literal" / "runs.csv")
    return {
        "map-aware": {n: guided[guided["obstacles"] == n]["completion"].tolist() for n in COUNTS},
        "the paper's inputs": {n: reach[reach["obstacles"] == n]["completion"].tolist() for n in COUNTS},
        "the literal paper": {n: literal[f"eval/obstacles_{n}/completion_rate"].tolist() for n in COUNTS},
    }


def _cell(mean: float, lo: float, hi: float) -> str:
    return f"{100 * mean:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


@pytest.fixture(scope="module")
def headline() -> dict[str, dict[int, tuple[float, float, float]]]:
    rates = _per_seed_rates()
    for setting, by_count in rates.items():
        assert all(len(r) == 3 for r in by_count.values()), (setting, by_count)  # 3 training seeds each
    return {s: {n: seeds_and_worlds(r, 1000) for n, r in by_count.items()} for s, by_count in rates.items()}


def _row(text: str, start: str) -> str:
    """The one table row of ``text`` that starts with ``start`` and quotes intervals."""
    rows = [line for line in text.splitlines() if line.startswith(f"| {start}") and re.search(r"\[\d", line)]
    assert len(rows) == 1, (start, rows)
    return rows[0]


def _beats(intervals: dict[int, tuple[float, float, float]]) -> bool:
    return all(100 * intervals[n][1] > PAPER_TABLE2[n]["completion"] for n in COUNTS)


def test_the_readme_quotes_each_setting_s_recomputed_completion_and_verdict(headline):
    text = (ROOT / "README.md").read_text()
    for setting, intervals in headline.items():
        row = _row(text, setting)
        assert " / ".join(_cell(*intervals[n]) for n in COUNTS) in row, (setting, row)
        verdict = row.rstrip(" |").rsplit("|", 1)[1].strip()
        assert verdict.startswith("yes" if _beats(intervals) else "no"), (setting, verdict)


def test_results_md_has_the_same_headline_table(headline):
    text = (ROOT / "experiments" / "RESULTS.md").read_text()
    for setting, intervals in headline.items():
        row = _row(text, setting)
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[1:4] == [_cell(*intervals[n]) for n in COUNTS], (setting, cells)
        assert cells[5] == ("at every count" if _beats(intervals) else "at none"), (setting, cells)


def test_the_readme_quotes_the_oracle_of_the_map_aware_worlds():
    heldout = pd.read_csv(RESULTS / "map_aware" / "heldout_runs.csv")
    oracle = heldout[(heldout["method"] == "policy=oracle") & (heldout["eval_seed"] == 7_000_000)]
    figures = " / ".join(f"{100 * oracle[oracle['obstacles'] == n]['completion'].item():.1f}" for n in COUNTS)
    assert f"completes {figures} % on 7,000,000+" in (ROOT / "README.md").read_text()


def test_a_seeds_and_worlds_interval_is_wider_than_the_seeds_alone():
    from uavexp.report.aggregate import across_seeds

    rates = [0.914, 0.906, 0.899]
    _, lo, hi = seeds_and_worlds(rates, 1000)
    _, t_lo, t_hi = across_seeds(rates)
    assert lo < t_lo and hi > t_hi
    assert re.fullmatch(r"\d+\.\d \[\d+\.\d, \d+\.\d\]", _cell(*seeds_and_worlds(rates, 1000)))
