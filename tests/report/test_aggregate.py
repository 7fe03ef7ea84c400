"""The aggregate statistics (uavexp.report.aggregate): small synthetic sets of runs with known answers, and the recorded
studies' numbers (written with rliable 1.2 before uavexp computed them itself) recomputed from their runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavexp.report import aggregate


def test_the_iqm_is_the_mean_of_the_middle_half():
    # 4 seeds x 2 tasks: 8 scores 0..7; the IQM drops the lowest and highest quarter: mean(2, 3, 4, 5) = 3.5
    scores = {"a": np.arange(8, dtype=float).reshape(4, 2) / 10}
    table = aggregate.iqm_table(scores, reps=300)
    row = table.iloc[0]
    assert row["iqm"] == pytest.approx(0.35) and row["runs"] == 4 and row["tasks"] == 2
    assert row["iqm_lo"] <= row["iqm"] <= row["iqm_hi"]


def test_a_dominating_variant_improves_with_probability_one_and_an_equal_one_with_one_half():
    low = np.array([[0.5, 0.6], [0.55, 0.65], [0.52, 0.61]])
    scores = {"reward=high": low + 0.3, "reward=low": low, "reward=same": low.copy()}
    refs = aggregate.references(list(scores), "low")
    assert refs == {"reward=high": "reward=low", "reward=same": "reward=low"}
    poi = aggregate.improvement(scores, refs, reps=300).set_index("group")
    assert poi.loc["reward=high", "probability"] == 1.0 and poi.loc["reward=high", "resolved"]
    assert poi.loc["reward=same", "probability"] == 0.5 and not poi.loc["reward=same", "resolved"]
    text = aggregate.to_markdown(aggregate.iqm_table(scores, reps=300), [poi.reset_index()])
    assert "| reward=high | reward=low | 1.00 [1.00, 1.00] | better |" in text
    assert "| reward=same | reward=low | 0.50" in text and "not resolved" in text


def test_counterparts_keep_the_other_overrides():
    groups = ["reward=paper selector=paper", "reward=shaped_charge selector=paper", "reward=paper selector=planner"]
    assert aggregate.references(groups, "shaped_charge") == {
        "reward=paper selector=paper": "reward=shaped_charge selector=paper"
    }  # the planner group has no shaped_charge counterpart


def test_score_matrices_read_completion_per_obstacle_count():
    runs = pd.DataFrame(
        {
            "eval/obstacles_0/completion_rate": [1.0, 0.9, 0.5],
            "eval/obstacles_5/completion_rate": [0.8, 0.7, np.nan],
        }
    )
    scores = aggregate.score_matrices(runs, [0, 5], pd.Series(["a", "a", "b"]))
    assert list(scores) == ["a"]  # b's run has no value at 5 obstacles
    np.testing.assert_array_equal(scores["a"], [[1.0, 0.8], [0.9, 0.7]])


def test_the_performance_profile_is_a_figure_per_group():
    fig = aggregate.profile_figure({"a": np.full((3, 2), 0.9), "b": np.full((3, 2), 0.4)}, reps=100)
    (ax,) = fig.axes
    assert [line.get_label() for line in ax.lines] == ["a", "b"]
    assert ax.lines[0].get_ydata()[50] == 1.0 and ax.lines[1].get_ydata()[50] == 0.0  # tau = 0.5


#: The recorded studies with aggregate statistics: their aggregate.csv and improvement.csv were written by
#: ``uavexp-report`` with rliable 1.2 (seeded); uavexp.report.aggregate must give the same numbers from their runs.csv.
STUDIES = ["reward_ablation", "reward_weights", "literal", "map_aware"]
RESULTS = Path(__file__).resolve().parents[2] / "experiments" / "results"


@pytest.mark.parametrize("study", STUDIES)
def test_the_recorded_studies_aggregate_statistics_are_recomputed_from_their_runs(study):
    from uavexp.report import study as report

    runs, _ = report.shared_overrides(pd.read_csv(RESULTS / study / "runs.csv"))
    grouped = report.with_groups(runs)
    scores = aggregate.score_matrices(grouped, report.obstacle_counts(runs), grouped["group"])
    got = aggregate.iqm_table(scores)
    recorded = pd.read_csv(RESULTS / study / "aggregate.csv")
    assert got["group"].tolist() == recorded["group"].tolist()  # the same ranking
    for column in ("iqm", "iqm_lo", "iqm_hi"):  # the CSV's round trip: the last bit
        np.testing.assert_allclose(got[column], recorded[column], rtol=0, atol=1e-12)
    poi = pd.concat(
        [aggregate.improvement(scores, aggregate.references(list(scores), r, "reward")) for r in report.REFERENCES]
    )
    recorded_poi = pd.read_csv(RESULTS / study / "improvement.csv")
    assert len(poi) == len(recorded_poi)
    if len(poi):
        both = poi.merge(recorded_poi, on=["group", "reference"], suffixes=("", "_recorded"))
        assert len(both) == len(poi)
        for column in ("probability", "lo", "hi"):
            np.testing.assert_allclose(both[column], both[f"{column}_recorded"], rtol=0, atol=1e-12)
        assert (both["resolved"] == both["resolved_recorded"]).all()


def test_the_bootstrap_resamples_runs_within_each_task_only():
    # Task 0's runs all score 0.1, task 1's all 0.9: any resample within tasks keeps the IQM at 0.5 exactly,
    # while a resample across tasks would not.
    scores = np.array([[0.1, 0.9], [0.1, 0.9], [0.1, 0.9]])
    ((point, lo, hi),) = aggregate.stratified_bootstrap({"a": (scores,)}, aggregate.iqm, reps=300).values()
    assert point[0] == lo[0] == hi[0] == 0.5


def test_unequal_run_counts_resample_each_matrix_independently():
    rng = np.random.default_rng(0)
    x, y = rng.random((3, 2)), rng.random((5, 2))
    est = aggregate.stratified_bootstrap({"xy": (x, y)}, aggregate.probability_of_improvement, reps=400)
    point, lo, hi = est["xy"]
    assert lo[0] <= point[0] <= hi[0] and 0.0 <= lo[0] < hi[0] <= 1.0
    again = aggregate.stratified_bootstrap({"xy": (x, y)}, aggregate.probability_of_improvement, reps=400)
    assert again["xy"][1][0] == lo[0]  # seeded: the same interval again
