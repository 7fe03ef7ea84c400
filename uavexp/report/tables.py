"""The records' rates and tables: completion and failure rates with Wilson intervals, SPL, the paper's Table II.

One record per episode (:func:`uavexp.experiment.evaluate.run_episodes`) holds its ``outcome``; the
summary has one row per obstacle count.

Example:
    >>> lo, hi = wilson_interval(90, 100)
    >>> round(lo, 3), round(hi, 3)
    (0.826, 0.945)
    >>> PAPER_TABLE2[5]["completion"]
    91.8
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from uavexp.sim.core import OUTCOMES

OUTCOME_NAMES = tuple(o for o in OUTCOMES if o is not None)
#: Table II of the paper, in percent: completion, collision, low battery, others (stuck).
PAPER_TABLE2 = {
    0: {"completion": 93.8, "collision": 0.0, "low_battery": 2.6, "stuck": 3.6},
    5: {"completion": 91.8, "collision": 2.4, "low_battery": 3.0, "stuck": 2.8},
    10: {"completion": 88.2, "collision": 3.4, "low_battery": 3.5, "stuck": 4.9},
}
RATE_NAMES = {"completion": "success", "collision": "collision", "low_battery": "low_battery", "stuck": "stuck"}


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def spl(records: pd.DataFrame) -> float:
    """Success weighted by path length (Anderson et al., 2018): mean of S·l / max(p, l).

    l is the oracle's shortest path (``shortest_path_m``), p the path flown. A
    success where the oracle found no feasible plan counts as l = p.

    Example:
        >>> recs = pd.DataFrame({"outcome": ["success", "success", "collision"],
        ...                      "path_length_m": [100.0, 200.0, 50.0], "shortest_path_m": [100.0, 100.0, 80.0]})
        >>> round(spl(recs), 3)  # (1 + 0.5 + 0) / 3
        0.5
    """
    success = (records["outcome"] == "success").to_numpy()
    p = records["path_length_m"].to_numpy(dtype=float)
    lengths = records["shortest_path_m"].to_numpy(dtype=float)
    lengths = np.where(np.isnan(lengths), p, lengths)
    ratio = np.divide(lengths, np.maximum(p, lengths), out=np.ones_like(p), where=np.maximum(p, lengths) > 0)
    return float(np.mean(success * ratio))


def summarize(records: pd.DataFrame) -> pd.DataFrame:
    """Per obstacle count: episodes, and each rate (fraction) with its Wilson 95% bounds."""
    rows = []
    for n, group in records.groupby("obstacles", sort=True):
        row: dict[str, Any] = {"obstacles": int(n), "episodes": len(group)}
        for rate, outcome in RATE_NAMES.items():
            k = int((group["outcome"] == outcome).sum())
            lo, hi = wilson_interval(k, len(group))
            row[f"{rate}_rate"] = k / len(group)
            row[f"{rate}_rate_lo"] = lo
            row[f"{rate}_rate_hi"] = hi
        row["mean_path_length_m"] = float(group["path_length_m"].mean())
        row["mean_energy_used_kj"] = float(group["energy_used_j"].mean() / 1000)
        row["mean_charges"] = float(group["charges"].mean())
        if "shortest_path_m" in group:
            row["spl"] = spl(group)
        rows.append(row)
    return pd.DataFrame(rows)


def metrics(summary: pd.DataFrame) -> dict[str, float]:
    """MLflow metrics: ``eval/obstacles_{N}/{rate}_rate`` and ``..._lo`` / ``..._hi``, fractions."""
    out: dict[str, float] = {}
    for _, row in summary.iterrows():
        prefix = f"eval/obstacles_{int(row['obstacles'])}"
        for rate in RATE_NAMES:
            for suffix in ("", "_lo", "_hi"):
                out[f"{prefix}/{rate}_rate{suffix}"] = float(row[f"{rate}_rate{suffix}"])
        out[f"{prefix}/mean_path_length_m"] = float(row["mean_path_length_m"])
        if "spl" in row and not pd.isna(row["spl"]):
            out[f"{prefix}/spl"] = float(row["spl"])
    out["eval/mean_completion_rate"] = float(summary["completion_rate"].mean())
    return out


def format_table(summary: pd.DataFrame, paper: bool = True) -> str:
    """Markdown breakdown table (percent, Wilson 95% intervals), with the paper's Table II beside it."""
    head = "| obstacles | episodes | completion % | collision % | low battery % | stuck % |"
    with_spl = "spl" in summary
    if with_spl:
        head += " SPL |"
    if paper:
        head += " paper: completion / collision / low battery / stuck % |"
    lines = [head, "|" + "---:|" * (head.count("|") - 1)]
    for _, row in summary.iterrows():
        cells = [str(int(row["obstacles"])), str(int(row["episodes"]))]
        for rate in RATE_NAMES:
            value, lo, hi = (100 * row[f"{rate}_rate{s}"] for s in ("", "_lo", "_hi"))
            cells.append(f"{value:.1f} [{lo:.1f}, {hi:.1f}]")
        if with_spl:
            cells.append(f"{row['spl']:.3f}")
        if paper:
            ref = PAPER_TABLE2.get(int(row["obstacles"]))
            cells.append(" / ".join(f"{ref[k]:.1f}" for k in RATE_NAMES) if ref else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
