"""A tiny two-variant sweep: its parent run carries the comparison, the aggregate statistics and the learning
curves; uavexp-report writes the same files."""

from __future__ import annotations

import pytest
from mlflow.tracking import MlflowClient
from runner_helpers import QUICK, run_cli, runs_of, uri_of

from uavexp.report.figures import learning_curves

#: Every test here starts processes, servers or trainings: the fast tier leaves them out. One worker of
#: ``--dist loadgroup`` takes them all: the module's sweep is trained once.
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("study_sweep")]

SWEEP = [
    "-m",
    "+experiment=reward_ablation",
    *QUICK,
    "train.timesteps=2048",
    "train.eval_freq=1024",
    "train.eval_episodes=6",
    "eval.episodes=6",
    "eval.trajectories=0",
    "render.episodes=0",
    "reward=paper,shaped_charge",
    "selector=planner",
    "seed=0,1",
]
FILES = {"report.md", "report.csv", "runs.csv", "completion.png", "aggregate.csv", "improvement.csv", "profile.png"}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    uri = uri_of(tmp)
    proc = run_cli("uavexp-train", [*SWEEP, f"tracking.uri={uri}"], tmp, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return tmp, uri


@pytest.mark.slow
def test_the_sweep_parent_carries_the_table_the_aggregate_statistics_and_the_curves(sweep):
    _, uri = sweep
    runs = runs_of(uri, "reward_ablation")
    (parent,) = [r for r in runs if r.data.tags.get("uavexp.kind") == "sweep"]
    assert len([r for r in runs if r.data.tags.get("uavexp.kind") == "train"]) == 4
    note = parent.data.tags["mlflow.note.content"]
    assert "## Aggregate statistics (IQM, stratified bootstrap)" in note and "## Learning curves" in note
    assert "| reward=paper | 2 | 3 |" in note  # the IQM row: 2 seeds x 3 obstacle counts
    assert "| reward=paper | reward=shaped_charge |" in note  # probability of improvement over shaped_charge
    files = {a.path.split("/")[-1] for a in MlflowClient(uri).list_artifacts(parent.info.run_id, "report")}
    assert FILES | {"curves.png"} <= files
    child = next(r for r in runs if r.data.tags.get("uavexp.kind") == "train")
    history = MlflowClient(uri).get_metric_history(child.info.run_id, "val/obstacles_10/success_rate")
    assert [m.step for m in history] == [1024, 2048]  # validation per obstacle count, every train.eval_freq


@pytest.mark.slow
def test_uavexp_report_writes_the_same_files(sweep, tmp_path):
    _, uri = sweep
    proc = run_cli("uavexp-report", ["experiment=reward_ablation", f"tracking.uri={uri}", f"out={tmp_path}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert FILES | {"curves.png"} <= {p.name for p in tmp_path.iterdir()}
    assert "## Aggregate statistics (IQM, stratified bootstrap)" in (tmp_path / "report.md").read_text()


def test_the_curve_figure_has_a_panel_per_metric_and_a_band_across_seeds():
    runs = [[(1, 0.2), (2, 0.5)], [(1, 0.4), (2, 0.7)]]
    fig = learning_curves({"return": {"a": runs, "b": runs[:1]}, "completion, 5 obstacles": {"a": runs}})
    assert [ax.get_title() for ax in fig.axes] == ["return", "completion, 5 obstacles"]
    first = fig.axes[0]
    assert [line.get_label() for line in first.lines] == ["a", "b"]
    assert list(first.lines[0].get_ydata()) == pytest.approx([0.3, 0.6])  # the mean across seeds
    assert len(first.collections) == 1  # one band: the group with two seeds


@pytest.mark.slow
def test_evaluations_on_a_fresh_range_add_the_held_out_table(sweep, tmp_path):
    from uavexp import api

    _, uri = sweep
    (trained, *_) = [r for r in runs_of(uri, "reward_ablation") if r.data.tags.get("uavexp.kind") == "train"]
    common = {"eval.seed": 7_000_000, "eval.episodes": 4, "eval.obstacles": [5], "render.episodes": 0,
              "eval.trajectories": 0, "tracking.uri": uri, "tracking.experiment": "reward_ablation"}  # fmt: skip
    api.evaluate(run=trained.info.run_id, **common, out_dir=tmp_path / "e1")
    api.evaluate(policy="heuristic", **common, out_dir=tmp_path / "e2")
    proc = run_cli("uavexp-report", ["experiment=reward_ablation", f"tracking.uri={uri}", f"out={tmp_path}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = (tmp_path / "report.md").read_text()
    assert "## Held-out test: worlds 7,000,000–7,000,003 per obstacle count" in text
    table = (tmp_path / "heldout.csv").read_text()
    reward = trained.data.tags["uavexp.choice.reward"]
    assert f"reward={reward}" in table and "policy=heuristic" in table
