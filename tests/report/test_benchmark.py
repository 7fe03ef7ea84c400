"""The benchmark report: methods x world families, its intervals, missing cells, the zero-shot table, the
aggregates across families, and uavexp-report on a real store whose runs span two families, merged with an
earlier part's runs.csv."""

from __future__ import annotations

import pandas as pd
import pytest
from runner_helpers import run_cli, uri_of

from uavexp.report import benchmark, mixtures


def _runs(world: str, method: str, rates: list[float], source: str = "") -> list[dict]:
    return [
        {
            "run_id": f"{world}-{method}-{k}",
            "kind": "train",
            "world": world,
            "method": method,
            "source": source,
            **{r: 0.0 for r in ("collision", "stuck")},
            "completion": c,
            "low_battery": 1.0 - c,
            **{f"{r}_lo": 0.0 for r in benchmark.RATES},
            **{f"{r}_hi": 1.0 for r in benchmark.RATES},
        }
        for k, c in enumerate(rates)
    ]


def test_cells_are_the_mean_with_a_t_interval_across_seeds_or_one_runs_own_interval():
    frame = pd.DataFrame(_runs("windy", "A2C", [0.80, 0.90, 0.85]) + _runs("urban5", "oracle", [0.97]))
    frame.loc[3, ["completion_lo", "completion_hi"]] = [0.95, 0.98]
    table = benchmark.matrix(frame)
    assert table["world"].tolist() == ["urban5", "windy"]  # the benchmark's row order
    a2c = table.iloc[1]
    assert a2c["seeds"] == 3 and a2c["completion"] == pytest.approx(0.85)
    # t(0.975, 2) = 4.303; sd 0.05; half-width 4.303 * 0.05 / sqrt(3)
    assert a2c["completion_hi"] - a2c["completion"] == pytest.approx(4.302653 * 0.05 / 3**0.5, rel=1e-5)
    oracle = table.iloc[0]
    assert (oracle["completion_lo"], oracle["completion_hi"]) == (0.95, 0.98)


def test_the_table_marks_the_cells_not_run_yet_and_orders_the_columns():
    frame = pd.DataFrame(_runs("windy", "oracle", [0.9]) + _runs("windy", "PPO (recipe)", [0.8, 0.82]))
    text = benchmark.matrix_markdown(benchmark.matrix(frame))
    header, _, *rows = text.strip().splitlines()
    assert header == "| world | PPO (recipe) | oracle |"
    assert len(rows) == len(benchmark.WORLDS)
    assert rows[0].startswith("| urban5 | not run yet | not run yet |")
    assert any(r.startswith("| windy | 81.0 [") and r.endswith("90.0 [0.0, 100.0] (1) |") for r in rows)
    fig = benchmark.heatmap_figure(benchmark.matrix(frame))
    assert len(fig.axes[0].texts) == 2  # one world x two methods


def test_a_cell_above_its_row_s_oracle_is_marked_and_explained():
    frame = pd.DataFrame(
        _runs("dynamic", "oracle", [0.86]) + _runs("dynamic", "A2C", [0.89, 0.90]) + _runs("urban5", "A2C", [0.5])
    )
    text = benchmark.matrix_markdown(benchmark.matrix(frame))
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert rows["dynamic"].count(benchmark.ABOVE_ORACLE) == 1 and "(2) ▲" in rows["dynamic"]
    assert benchmark.ABOVE_ORACLE not in rows["urban5"]  # no oracle in that row: nothing to compare
    assert text.strip().endswith("where the oracle is no ceiling.")


def test_zero_shot_runs_are_labelled_by_the_run_they_evaluated():
    trained = _runs("urban5", "PPO (recipe)", [0.9])
    zero = _runs("grid_city", "PPO (recipe)", [0.5], source=trained[0]["run_id"])
    own, shot = benchmark.split_zero_shot(pd.DataFrame(trained + zero))
    assert own["world"].tolist() == ["urban5"]
    assert shot["method"].tolist() == ["PPO (recipe), trained on urban5"] * 2
    assert shot["world"].tolist() == ["urban5", "grid_city"]  # its own family's result, then the zero-shot one


def test_a_run_re_tested_on_its_own_family_counts_there_and_the_table_holds_the_freshest_range():
    trained = _runs("urban5", "A2C", [0.90, 0.80])  # tested at the end of training on the older range
    retests = _runs("urban5", "zz", [0.70], source=trained[0]["run_id"]) + _runs("urban5", "zz", [0.60], source="x")
    trained += _runs("urban5", "oracle", [0.95])  # a baseline on the fresh range
    for row, seed in zip(trained + retests, [6_000_000, 6_000_000, 8_000_000, 8_000_000, 8_000_000]):
        row.update(eval_seed=seed, seed=len(row["run_id"]) % 3, setting="map_free")
    own, zero = benchmark.split_zero_shot(pd.DataFrame(trained + retests))
    retest = own[own["source"] == trained[0]["run_id"]].iloc[0]
    assert (retest["method"], retest["seed"]) == ("A2C", trained[0]["seed"])  # the trained run's, not the eval's
    assert zero["world"].tolist() == ["urban5"] and zero["method"].tolist() == ["run x"]  # an unknown run's: zero-shot
    fresh, first = benchmark.freshest_range(own)
    assert first == 8_000_000 and sorted(fresh["method"]) == ["A2C", "oracle"]
    cells = benchmark.matrix(fresh).set_index("method")
    assert cells.loc["A2C", "seeds"] == 1 and cells.loc["A2C", "completion"] == pytest.approx(0.70)


def _setting(rates: dict[str, dict[str, list[float]]]) -> pd.DataFrame:
    rows = []
    for world, methods in rates.items():
        for method, values in methods.items():
            for seed, row in enumerate(_runs(world, method, values)):
                rows.append({**row, "seed": seed, "setting": "map_free"})
    return pd.DataFrame(rows)


def test_aggregates_normalize_by_the_oracle_and_leave_out_a_family_still_running():
    runs = _setting(
        {
            "urban5": {"oracle": [0.8], "heuristic": [0.6], "A2C": [0.4, 0.8, 0.8]},
            "windy": {"oracle": [1.0], "heuristic": [0.5], "A2C": [0.9, 0.9, 0.2]},
            "grid_city": {"oracle": [1.0], "heuristic": [0.5], "A2C": [0.9]},  # 1 of 3 seeds in: left out
        }
    )
    scores, families = benchmark.normalized_scores(runs)
    assert families == ["urban5", "windy"] and sorted(scores) == ["A2C", "heuristic"]
    assert scores["A2C"].tolist() == [[0.5, 0.9], [1.0, 0.9], [1.0, 0.2]]  # seeds x families, / the oracle
    table, _ = benchmark.aggregates(runs, reps=200)
    a2c = table.set_index("method").loc["A2C"]
    assert a2c["iqm"] == pytest.approx(0.825)  # (0.2, 0.5, 0.9, 0.9, 1.0, 1.0) less one at each end
    # P(A2C > heuristic): urban5 2 of 3 runs above 0.75, windy 2 of 3 above 0.5
    assert a2c["p_heuristic"] == pytest.approx(2 / 3) and a2c["p_lo"] <= 2 / 3 <= a2c["p_hi"]
    text = benchmark.aggregates_markdown(table, families)
    assert "Families: urban5, windy." in text and "| A2C | 3 | 2 | 0.825 [" in text
    assert "no aggregates" in benchmark.aggregates_markdown(*benchmark.aggregates(runs[runs["method"] != "oracle"]))


def test_a_lever_run_on_one_family_is_left_out_of_the_aggregates_and_named_instead_of_shrinking_them():
    runs = _setting(
        {
            "urban5": {"oracle": [0.8], "heuristic": [0.6], "A2C": [0.4, 0.8, 0.8]},
            "windy": {"oracle": [1.0], "heuristic": [0.5], "A2C": [0.9, 0.9, 0.2], "A2C, lever": [1.0] * 3},
        }
    )
    scores, families = benchmark.normalized_scores(runs)
    assert families == ["urban5", "windy"] and sorted(scores) == ["A2C", "heuristic"]
    assert benchmark.partial_methods(runs) == ["A2C, lever"]
    table, families = benchmark.aggregates(runs, reps=200)
    text = benchmark.aggregates_markdown(table, families, benchmark.partial_methods(runs))
    assert "Families: urban5, windy. Left out, run on fewer families: A2C, lever." in text


@pytest.mark.e2e
@pytest.mark.slow
def test_uavexp_report_writes_the_benchmark_of_runs_on_two_families(tmp_path):
    uri = uri_of(tmp_path)
    args = ["-m", "+experiment=benchmark_baselines", "policy=heuristic,oracle", "world=urban5,windy"]
    args += ["setting=map_free", "eval.episodes=8"]
    proc = run_cli("uavexp-eval", [*args, "render.episodes=0", "eval.trajectories=0", f"tracking.uri={uri}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "report"
    proc = run_cli("uavexp-report", ["experiment=benchmark", f"tracking.uri={uri}", f"out={out}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = (out / "report.md").read_text().splitlines()
    first = lines.index("| world | heuristic | oracle |")  # the first table: a row per family
    rows = {line.split(" | ")[0].lstrip("| "): line for line in lines[first + 2 : first + 2 + len(benchmark.WORLDS)]}
    assert list(rows) == list(benchmark.WORLDS)
    assert "(1) |" in rows["urban5"] and "(1) |" in rows["windy"] and "not run yet" in rows["grid_city"]
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs["world"]) == ["urban5", "urban5", "windy", "windy"] and set(runs["obstacles"]) == {5}
    assert set(runs["setting"]) == {"map_free"} and set(runs["eval_seed"]) == {8_000_000}  # the fresh test range
    assert any(line.startswith("Test worlds: each run's worlds of its family from seed 8,000,000") for line in lines)
    assert (out / "heatmap_map_free.png").stat().st_size > 1000  # the setting's table
    assert "## Setting `map_free`" in lines
    assert (out / "profile_map_free.png").stat().st_size > 1000  # the aggregates across the two families
    assert pd.read_csv(out / "aggregate_map_free.csv")["method"].tolist() == ["heuristic"]
    # An earlier part on another store: its rows join this store's, its setting gets its own table.
    part = runs.assign(run_id=[f"part-{i}" for i in range(len(runs))], setting="map_aware", completion=0.5)
    part.to_csv(tmp_path / "part.csv", index=False)
    merged = tmp_path / "merged"
    args = ["experiment=benchmark", f"tracking.uri={uri}", f"out={merged}", f"parts={tmp_path / 'part.csv'}"]
    proc = run_cli("uavexp-report", args, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    both = pd.read_csv(merged / "runs.csv")
    assert len(both) == 2 * len(runs) and set(both["setting"]) == {"map_free", "map_aware"}
    text = (merged / "report.md").read_text()
    assert "## Setting `map_aware`" in text and f"the earlier parts `{tmp_path / 'part.csv'}`" in text
    # A file that is no runs.csv is refused, naming the key, with exit 2 and no report.
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    args = [*args[:2], f"out={tmp_path / 'none'}", f"parts={tmp_path / 'bad.csv'}"]
    proc = run_cli("uavexp-report", args, tmp_path)
    assert proc.returncode == 2 and "invalid parts=" in proc.stderr and "not a benchmark runs.csv" in proc.stderr
    assert not (tmp_path / "none").exists()


def test_a_generalist_counts_on_each_family_and_a_run_without_a_family_only_there():
    trained = _runs("urban5", "PPO (tuned)", [0.9, 0.8])
    trained[0].update(train_worlds="urban5 windy", leave_out="")  # the generalist
    trained[1].update(train_worlds="urban5 windy", leave_out="windy")  # trained on urban5 alone, tested on windy
    tests = _runs("windy", "x", [0.7], source=trained[0]["run_id"]) + _runs(
        "windy", "x", [0.6], source="urban5-PPO (tuned)-1"
    )
    tests[1]["run_id"] = "held-out"
    specialist = _runs("windy", "A2C", [0.95])
    frame = pd.DataFrame(trained + tests + specialist).fillna({"train_worlds": "", "leave_out": ""})
    frame = frame.assign(seed=[3, 4, 0, 0, 0], setting="map_free")
    own, zero = benchmark.split_zero_shot(mixtures.place_mixtures(frame))
    cells = benchmark.matrix(own).set_index(["world", "method"])["completion"]
    assert cells[("urban5", mixtures.GENERALIST)] == 0.9 and cells[("windy", mixtures.GENERALIST)] == 0.7
    assert cells[("windy", mixtures.LEFT_OUT)] == 0.6 and ("urban5", mixtures.LEFT_OUT) not in cells
    assert zero.empty and set(own.loc[own["method"] == mixtures.GENERALIST, "seed"]) == {3}
    assert [mixtures.tested_on(r) for _, r in frame.iloc[:2].iterrows()] == [["urban5", "windy"], ["windy"]]
    text = benchmark.leave_one_out_markdown(benchmark.matrix(own).drop(columns="setting"))
    assert text.splitlines()[2].startswith("| windy | the experiment file's | 60.0 [")
    assert "| A2C (tuned)" not in text and "A2C: 95.0" in text


def test_a_training_run_that_sets_a_lever_on_its_command_line_is_its_own_method():
    from types import SimpleNamespace

    def run(run_id: str, overrides: str, kind: str = "train") -> SimpleNamespace:
        tags = {"uavexp.kind": kind, "uavexp.overrides": overrides, "uavexp.choice.algo": "ppo_protocol",
                "uavexp.choice.world": "grid_city", "uavexp.choice.setting": "map_free"}  # fmt: skip
        return SimpleNamespace(run_id=run_id, name=run_id, tags=tags, params={"seed": "0", "eval.seed": "2000000"},
                               metrics={"eval/obstacles_40/completion_rate": 0.8})  # fmt: skip

    frame = benchmark.runs_frame(
        [
            run("a", "seed=0 render.episodes=2"),
            run("b", "world.observation=memory seed=0"),
            run("c", "world.observation=memory train.warm_start=heuristic seed=0"),
            run("d", "policy=heuristic world.observation=memory", "eval"),
            run("e", "world.observation=memory algo.kwargs.gamma=0.995 seed=0"),
            run("f", "world.observation=memory reward.progress_gamma=0.98 seed=0"),
            run("g", "policy=heuristic selector=reach selector.wind_aware=true world.observation=memory", "eval"),
            run("h", "run=b world=grid_city selector.wind_aware=true", "eval"),
            run("i", "run=b world=grid_city", "eval"),
        ]
    )
    labels = [
        "PPO (tuned)",
        "PPO (tuned), memory",
        "PPO (tuned), memory, train.warm_start=heuristic",
        "heuristic",
        "PPO (tuned), memory, algo.kwargs.gamma=0.995",
        "PPO (tuned), memory, reward.progress_gamma=0.98",
        "heuristic, selector.wind_aware=true",
        "PPO (tuned)",
        "PPO (tuned)",
    ]
    assert frame["method"].tolist() == labels
    # A re-test with a lever of its own (the charge decision's) is its run's method with that lever, beside
    # the plain re-test of the same run on the same worlds.
    own, _ = benchmark.split_zero_shot(frame.assign(world="grid_city"))
    retests = own.set_index("run_id").loc[["h", "i"], "method"].tolist()
    assert retests == ["PPO (tuned), memory, selector.wind_aware=true", "PPO (tuned), memory"]
