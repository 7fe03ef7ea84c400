"""The tuning studies' table (experiments/results/tuning/README.md) from their trials.csv files.

python experiments/results/tuning/summarize.py
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
ALGOS = ("ppo", "a2c", "dqn", "maskable_ppo", "recurrent_ppo")


def _family_rates(t: pd.DataFrame, trial: pd.Series) -> dict[str, float]:
    """Mean completion over the seeds per family of one trial's row."""
    cols = [c for c in t if c.startswith("user_attrs_completion_")]
    families = sorted({c.removeprefix("user_attrs_completion_").rsplit("_s", 1)[0] for c in cols})
    return {f: float(trial[[c for c in cols if c.rsplit("_s", 1)[0].endswith(f"_{f}")]].mean()) for f in families}


def row(algo: str) -> str:
    path = HERE / algo / "trials.csv"
    if not path.is_file():
        return f"| {algo} | not run yet | | | | |"
    t = pd.read_csv(path, parse_dates=["datetime_start", "datetime_complete"])
    done = t[t["state"] == "COMPLETE"]
    best = done.loc[done["value"].idxmax()]
    hours = (t["datetime_complete"] - t["datetime_start"]).dt.total_seconds().sum() / 3600
    start = t.loc[t["number"] == 0, "value"].iloc[0]
    rates = _family_rates(t, best)
    weakest = min(rates, key=rates.__getitem__)
    pruned = int((t["state"] == "PRUNED").sum())
    counted = len(done) + pruned  # a trial killed with its session (FAIL) is not one of the 16
    failed = int((t["state"] == "FAIL").sum())
    note = f", {failed} killed with its session, not counted" if failed else ""
    running = " of 16 so far, in progress" if counted < 16 or (t["state"] == "RUNNING").any() else ""
    return (
        f"| {algo} | {counted}{running} ({len(done)} complete, {pruned} pruned{note}) | {100 * start:.1f} | "
        f"{100 * best['value']:.1f} (trial {int(best['number'])}) | {weakest} {100 * rates[weakest]:.1f} | "
        f"{hours:.1f} |"
    )


def main() -> None:
    lines = [
        "| method | trials | trial 0, the preset (%) | best (%) | its weakest family (%) | trials' time (job-hours) |",
        "|---|---|---:|---:|---|---:|",
        *(row(a) for a in ALGOS),
    ]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
