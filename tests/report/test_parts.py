"""A benchmark run in parts: earlier parts' runs.csv read once each, and a cell run again in the store replacing
the part's row."""

from __future__ import annotations

import pandas as pd
import pytest

from uavexp.report import benchmark
from uavexp.report.parts import merge_parts, read_parts


def _rows(world: str, method: str, rates: list[float]) -> list[dict]:
    """Rows of a part's runs.csv: one run per completion rate, every rate's interval present."""
    rest = {f"{r}{s}": 0.0 for r in benchmark.RATES for s in ("", "_lo", "_hi")}
    return [{**rest, "run_id": f"{world}-{method}-{k}", "kind": "train", "world": world, "method": method,
             "source": "", "completion": c} for k, c in enumerate(rates)]  # fmt: skip


def test_a_part_given_twice_counts_its_runs_once(tmp_path):
    part = pd.DataFrame(_rows("urban5", "A2C", [0.9, 0.8])).assign(seed=[0, 1], eval_seed=8_000_000, obstacles=5)
    part.assign(setting="map_free").to_csv(tmp_path / "part.csv", index=False)
    assert read_parts([tmp_path / "part.csv", tmp_path / "part.csv"])["run_id"].tolist() == part["run_id"].tolist()
    with pytest.raises(ValueError, match=r"invalid parts=.*no such file"):
        read_parts([tmp_path / "missing.csv"])


def test_a_cell_run_again_in_the_store_replaces_the_part_s_row_and_the_other_rows_stay():
    part = pd.DataFrame(_rows("multi_cs", "oracle", [0.966, 0.9])).assign(seed=0, eval_seed=8_000_000, obstacles=5)
    part = part.assign(setting=["map_aware", "map_free"], kind="eval", source="")
    store = part.iloc[:1].assign(run_id="rerun", completion=0.97)  # the oracle evaluated again after a fix
    merged = merge_parts(store, part)
    assert merged["run_id"].tolist() == ["rerun", part["run_id"].iloc[1]]
    assert merged["completion"].tolist() == [0.97, 0.9]
    other = store.assign(eval_seed=6_000_000)  # another test range is another cell
    assert len(merge_parts(other, part)) == 3
