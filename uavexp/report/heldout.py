"""The held-out test of an experiment: its evaluation runs of trained runs and of baselines, per seed range.

The project's protocol (experiments/RESULTS.md): every decision is taken on tuning or validation worlds (a
training run's own evaluation, ``eval.seed``), then each trained run is tested once on a fresh range
(``uavexp-eval run=ID eval.seed=S``) and the baselines on the same worlds (``uavexp-eval policy=oracle
eval.seed=S``). This module collects those evaluation runs of an MLflow experiment: each is a row of its
*method* (the trained run's group, :func:`uavexp.report.aggregate.group_of` of its overrides, or ``policy=NAME``;
with the evaluation's own changes, such as ``selector.margin=0``, appended), its training seed and its test
range. A cell is the mean rate across training seeds with a 95% Student-t interval (one run: its Wilson
interval), as in the reports. ``uavexp-report`` adds the table to ``report.md`` and writes ``heldout.csv``.

Example:
    >>> frame = pd.DataFrame({"eval_seed": [7_000_000] * 3, "method": ["defaults"] * 3, "seed": [0, 1, 2],
    ...                       "episodes": [1000] * 3, "obstacles": [10] * 3,
    ...                       "completion": [0.96, 0.95, 0.97], "completion_lo": [0.94] * 3,
    ...                       "completion_hi": [0.98] * 3})
    >>> cell = heldout_table(frame).iloc[0]
    >>> int(cell["seeds"]), round(float(cell["completion"]), 3), round(float(cell["completion_lo"]), 3)
    (3, 0.96, 0.935)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

from uavexp import tracking
from uavexp.report.aggregate import group_of, interval_of

RATES = ("completion", "collision", "low_battery", "stuck")
#: An evaluation's overrides that say which model and where, not how: left out of its method's name.
_WHICH = ("run=", "eval.seed=", "eval.episodes=", "render.", "eval.trajectories=", "eval.batch_size=")


def _changes(overrides: str) -> list[str]:
    """A run's overrides that change what is measured (e.g. ``selector.margin=0``): not its seed, bookkeeping,
    test range or renders."""
    return [o for o in group_of(overrides).split() if o != "defaults" and not o.startswith(_WHICH)]


def heldout_frame(evals: Sequence[tracking.RunRecord], trained: dict[str, tracking.RunRecord]) -> pd.DataFrame:
    """One row per (evaluation run, obstacle count): its method, training seed, test range and rates.

    :param evals: finished evaluation runs (``uavexp.kind`` = eval) of trained runs or of baselines; others
        (the shipped policy's, with neither) are left out.
    :param trained: the evaluated training runs by id (``uavexp.evaluated_run``).
    """
    rows: list[dict[str, Any]] = []
    for run in evals:
        overrides = run.tags.get("uavexp.overrides", "")
        source = trained.get(run.tags.get("uavexp.evaluated_run", ""))
        policy = next((o.split("=", 1)[1] for o in overrides.split() if o.startswith("policy=")), None)
        if source is not None:
            method = " ".join(_changes(source.tags.get("uavexp.overrides", ""))) or "defaults"
            seed = int(source.params.get("seed", 0))
        elif policy is not None:
            method, seed = f"policy={policy}", int(run.params.get("seed", 0))
        else:
            continue
        changes = [o for o in _changes(overrides) if not o.startswith("policy=")]
        method = " ".join([method, *changes]) if changes else method
        for key in run.metrics:
            if not (key.startswith("eval/obstacles_") and key.endswith("/completion_rate")):
                continue
            prefix = key.rsplit("/", 1)[0]
            row: dict[str, Any] = {
                "eval_seed": int(run.params.get("eval.seed", 0)),
                "method": method,
                "seed": seed,
                "episodes": int(run.params.get("eval.episodes", 0)),
                "obstacles": int(prefix.split("_")[1]),
                "eval_run": run.run_id,
                "trained_run": source.run_id if source is not None else "",
            }
            for rate in RATES:
                for end in ("", "_lo", "_hi"):
                    row[f"{rate}{end}"] = run.metrics.get(f"{prefix}/{rate}_rate{end}", float("nan"))
            rows.append(row)
    return pd.DataFrame(rows)


def heldout_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (test range, method, obstacle count): training seeds, each rate's mean and 95% interval."""
    rows = []
    for (eval_seed, method, n), g in frame.groupby(["eval_seed", "method", "obstacles"], sort=True):
        row: dict[str, Any] = {"eval_seed": eval_seed, "method": method, "obstacles": n, "seeds": g["seed"].nunique()}
        row["episodes"] = int(g["episodes"].iloc[0])
        for rate in (r for r in RATES if r in g):
            mean, lo, hi = interval_of(g, rate)
            row.update({rate: mean, f"{rate}_lo": lo, f"{rate}_hi": hi})
        rows.append(row)
    return pd.DataFrame(rows)


def _cell(row: pd.Series, rate: str) -> str:
    if rate not in row or pd.isna(row[rate]):
        return "–"
    text = f"{100 * row[rate]:.1f}"
    if pd.notna(row.get(f"{rate}_lo")) and pd.notna(row.get(f"{rate}_hi")):
        text += f" [{100 * row[f'{rate}_lo']:.1f}, {100 * row[f'{rate}_hi']:.1f}]"
    return text


def heldout_markdown(table: pd.DataFrame) -> str:
    """A section per test range: methods × obstacle counts, completion and failures with intervals."""
    parts = []
    for eval_seed, t in table.groupby("eval_seed", sort=True):
        episodes = int(t["episodes"].max())
        parts += [
            f"## Held-out test: worlds {eval_seed:,}–{eval_seed + episodes - 1:,} per obstacle count",
            "",
            "Each trained run evaluated once on these worlds (`uavexp-eval run=ID eval.seed="
            f"{eval_seed}`), the baselines on the same ones; mean across training seeds with a 95% t-interval "
            "(one run: its Wilson interval).",
            "",
            "| method | obstacles | seeds | completion % | collision % | low battery % | stuck % |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        for _, row in t.iterrows():
            cells = [f"`{row['method']}`", str(row["obstacles"]), str(row["seeds"])]
            parts.append("| " + " | ".join(cells + [_cell(row, r) for r in RATES]) + " |")
        parts.append("")
    return "\n".join(parts)


def collect(experiment: str, uri: str | None) -> pd.DataFrame:
    """:func:`heldout_frame` of experiment ``experiment`` in store ``uri`` (empty: no such evaluations)."""
    client = tracking.connect(uri)
    evals = tracking.search_runs(client, experiment, "tags.`uavexp.kind` = 'eval' and attributes.status = 'FINISHED'")
    trained: dict[str, tracking.RunRecord] = {}
    for run_id in {r.tags.get("uavexp.evaluated_run", "") for r in evals} - {""}:
        try:
            trained[run_id] = tracking.get_run(client, run_id)
        except ValueError:  # a training run deleted since: its evaluations are left out
            continue
    return heldout_frame(evals, trained)
