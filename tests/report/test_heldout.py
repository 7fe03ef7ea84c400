"""The held-out test table: evaluation runs grouped by the trained run's method and the test range."""

from __future__ import annotations

import math

import pytest

from uavexp.report.heldout import heldout_frame, heldout_markdown, heldout_table
from uavexp.tracking import RunRecord


def _run(run_id: str, kind: str, overrides: str, params: dict[str, str], metrics: dict[str, float], **tags: str):
    return RunRecord(run_id, run_id, "FINISHED", "1", {"uavexp.kind": kind, "uavexp.overrides": overrides, **tags},
                     params, metrics)  # fmt: skip


def _rates(n: int, completion: float) -> dict[str, float]:
    rates = {"completion": completion, "collision": 0.0, "low_battery": 1.0 - completion, "stuck": 0.0}
    out = {}
    for rate, value in rates.items():
        out |= {f"eval/obstacles_{n}/{rate}_rate": value, f"eval/obstacles_{n}/{rate}_rate_lo": value - 0.01,
                f"eval/obstacles_{n}/{rate}_rate_hi": value + 0.01}  # fmt: skip
    return out


TRAINED = {
    f"t{s}": _run(
        f"t{s}",
        "train",
        f"world.observation=guided seed={s} eval.seed=2000000 render.episodes=0",
        {"seed": str(s)},
        _rates(10, 0.9),
    )
    for s in range(3)
}


def _eval(run_id: str, overrides: str, completion: float, evaluated: str | None = None, seed: int = 7_000_000):
    tags = {"uavexp.evaluated_run": evaluated} if evaluated else {}
    params = {"eval.seed": str(seed), "eval.episodes": "1000", "seed": "0"}
    return _run(run_id, "eval", overrides, params, _rates(10, completion), **tags)


EVALS = [
    *[
        _eval(f"e{s}", f"run=t{s} eval.seed=7000000 tracking.experiment=x", c, f"t{s}")
        for s, c in enumerate((0.95, 0.96, 0.97))
    ],
    _eval("m0", "run=t0 selector.margin=0.0 eval.seed=7000000", 0.94, "t0"),
    _eval("o", "policy=oracle eval.seed=7000000 render.episodes=0", 0.965),
    _eval("old", "policy=oracle", 0.969, seed=1_000_000),
    _eval("shipped", "eval.seed=7000000", 0.5),  # the shipped policy: neither a run nor a baseline
    _eval("gone", "run=deleted eval.seed=7000000", 0.1, "deleted"),  # its training run is not in the store
]


def test_evaluations_are_grouped_by_the_trained_runs_method_and_the_test_range():
    frame = heldout_frame(EVALS, TRAINED)
    assert set(frame["eval_run"]) == {"e0", "e1", "e2", "m0", "o", "old"}
    table = heldout_table(frame).set_index(["eval_seed", "method"])
    guided = table.loc[(7_000_000, "world.observation=guided")]
    assert guided["seeds"] == 3 and guided["completion"] == pytest.approx(0.96)
    # Three seeds: the t-interval across them (t(2) = 4.303, sd 0.01), not a run's Wilson interval.
    assert guided["completion_lo"] == pytest.approx(0.96 - 4.303 * 0.01 / math.sqrt(3), abs=1e-4)
    margin = table.loc[(7_000_000, "world.observation=guided selector.margin=0.0")]
    assert margin["seeds"] == 1 and (margin["completion_lo"], margin["completion_hi"]) == pytest.approx((0.93, 0.95))
    assert table.loc[(7_000_000, "policy=oracle"), "completion"] == pytest.approx(0.965)
    assert table.loc[(1_000_000, "policy=oracle"), "completion"] == pytest.approx(0.969)


def test_the_markdown_has_a_section_per_test_range():
    text = heldout_markdown(heldout_table(heldout_frame(EVALS, TRAINED)))
    assert "## Held-out test: worlds 1,000,000–1,000,999 per obstacle count" in text
    assert "## Held-out test: worlds 7,000,000–7,000,999 per obstacle count" in text
    assert "| `world.observation=guided` | 10 | 3 | 96.0 [93.5, 98.5] |" in text
