"""Aggregate statistics of runs across training seeds and tasks, after Agarwal et al. (2021), "Deep RL at the
edge of the statistical precipice", on numpy and scipy.

A group's scores are a matrix: one row per training seed, one column per task (an obstacle count of the
test protocol, or a world family), each entry a run's completion rate there. With stratified-bootstrap 95%
intervals (runs resampled within each task, :func:`stratified_bootstrap`):

- the interquartile mean (IQM) of a group's scores, the robust aggregate across seeds and tasks;
- the probability of improvement P(X > Y) of a group over a reference, the chance that a run of X beats a
  run of Y on a task, averaged over tasks; a difference is *resolved* when its interval excludes 0.5;
- the performance profile: the share of a group's runs whose completion exceeds each threshold tau.

The methods are rliable's (archived by its authors in 2025, and pinning ``arch < 8``, which does not import
with pandas 3); the draws are the ones rliable 1.2 made under the same seed, so the recorded reports keep
their numbers (tests/report/test_aggregate.py recomputes them from their ``runs.csv``).

Example:
    >>> import numpy as np
    >>> good, bad = np.full((3, 2), 0.9), np.full((3, 2), 0.5)
    >>> table = iqm_table({"good": good, "bad": bad}, reps=200)
    >>> table.set_index("group")["iqm"].round(2).to_dict()
    {'good': 0.9, 'bad': 0.5}
    >>> poi = improvement({"good": good, "bad": bad}, {"good": "bad"}, reps=200)
    >>> poi[["group", "reference", "probability", "resolved"]].values.tolist()
    [['good', 'bad', 1.0, True]]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def t95(df: int) -> float:
    """Two-sided 95% Student-t quantile with ``df`` degrees of freedom."""
    from scipy.stats import t

    return float(t.ppf(0.975, df))


def across_seeds(values: Sequence[float]) -> tuple[float, float, float]:
    """Mean and 95% t-interval of per-seed values (clipped to [0, 1]); NaN bounds for a single value.

    >>> [round(v, 3) for v in across_seeds([0.9, 0.92, 0.94])]
    [0.92, 0.87, 0.97]
    """
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan"), float("nan")
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = t95(n - 1) * sd / math.sqrt(n)
    return mean, max(0.0, mean - half), min(1.0, mean + half)


def seeds_and_worlds(
    rates: Sequence[float], episodes: int, reps: int = 20_000, seed: int = 0
) -> tuple[float, float, float]:
    """Mean of per-seed rates and a 95% bootstrap interval that covers both the training seeds and the test
    worlds: each resample draws the seeds with replacement and, for the worlds, each drawn seed's rate anew
    as a binomial count of ``episodes`` at its measured rate. All seeds ran on the same worlds, so their
    world draws are taken fully correlated (one uniform per resample, each seed's binomial quantile of it):
    the widest the worlds' share can be, an interval that does not overstate what 3 seeds on 1000 worlds
    show. For one seed it is the worlds' interval alone.

    >>> mean, lo, hi = seeds_and_worlds([0.969, 0.969, 0.969], 1000)
    >>> round(mean, 3), lo < 0.969 < hi, round(hi - lo, 3)  # 3 equal seeds: the worlds' width remains
    (0.969, True, 0.021)
    """
    from scipy.stats import binom

    p = np.asarray(rates, dtype=float)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(p), size=(reps, len(p)))
    u = rng.random(reps)[:, None]
    drawn = binom.ppf(u, episodes, p[picks]) / episodes
    lo, hi = np.percentile(drawn.mean(axis=1), [2.5, 97.5])
    return float(p.mean()), float(lo), float(hi)


def interval_of(runs: pd.DataFrame, column: str) -> tuple[float, float, float]:
    """Mean of ``column`` across the rows of ``runs`` (one per training seed) and its 95% interval: the
    t-interval across seeds (:func:`across_seeds`), or for one row its own ``column_lo`` / ``column_hi``
    (the run's Wilson interval).

    >>> interval_of(pd.DataFrame({"c": [0.9], "c_lo": [0.88], "c_hi": [0.92]}), "c")
    (0.9, 0.88, 0.92)
    """
    values = runs[column].astype(float).tolist()
    mean, lo, hi = across_seeds(values)
    if len(values) == 1:
        lo, hi = float(runs[f"{column}_lo"].iloc[0]), float(runs[f"{column}_hi"].iloc[0])
    return mean, lo, hi


#: Overrides (of ``uavexp.overrides``, a run's command line) that do not change what is measured: left out
#: of a run's group.
_NOT_SWEPT = ("seed=", "tracking.", "hydra", "train.progress_bar=", "train.torch_threads=", "resume=")


def group_of(overrides: str) -> str:
    """A run's group: its command-line overrides except the seed and bookkeeping, e.g. ``reward=paper``."""
    kept = sorted(o for o in str(overrides or "").split() if not o.lstrip("+~").startswith(_NOT_SWEPT))
    return " ".join(kept) or "defaults"


#: Bootstrap resamples of every interval (rliable's default was 50,000; 2,000 keep a report within a second).
REPS = 2000
#: The thresholds of the performance profile: completion from 0 to 1.
TAUS = np.linspace(0.0, 1.0, 101)


def score_matrices(runs: pd.DataFrame, counts: Sequence[int], groups: pd.Series) -> dict[str, np.ndarray]:
    """Per group: the (seeds, tasks) matrix of completion rates, tasks the obstacle counts ``counts``.

    :param runs: one row per run, with ``eval/obstacles_{N}/completion_rate`` columns.
    :param groups: the group of each row of ``runs``.
    """
    columns = [f"eval/obstacles_{n}/completion_rate" for n in counts]
    out: dict[str, np.ndarray] = {}
    for group, rows in runs.assign(_group=groups.to_numpy()).groupby("_group", sort=True):
        matrix = rows[columns].to_numpy(dtype=float)
        out[str(group)] = matrix[~np.isnan(matrix).any(axis=1)]
    return {g: m for g, m in out.items() if len(m)}


def iqm(scores: np.ndarray) -> np.ndarray:
    """The interquartile mean of each score matrix in the batch ``scores`` (resamples, runs, tasks): the mean
    of its middle half (25% trimmed at each end).

    >>> iqm(np.arange(8, dtype=float).reshape(1, 4, 2))  # mean(2, 3, 4, 5)
    array([3.5])
    """
    from scipy.stats import trim_mean

    return np.asarray(trim_mean(scores.reshape(len(scores), -1), proportiontocut=0.25, axis=1), dtype=float)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) for each pair of score matrices in the batches ``x`` and ``y`` (resamples, runs, tasks): per
    task the chance that a run of ``x`` scores above a run of ``y`` (ties count one half: the Mann-Whitney U
    statistic over ``nx * ny``), averaged over tasks.

    >>> probability_of_improvement(np.array([[[0.9], [0.7]]]), np.array([[[0.8], [0.7]]]))
    array([0.625])
    """
    pairs_x, pairs_y = x[:, :, None, :], y[:, None, :, :]
    wins = (pairs_x > pairs_y).sum(axis=(1, 2)) + 0.5 * (pairs_x == pairs_y).sum(axis=(1, 2))
    return np.asarray(np.mean(wins / (x.shape[1] * y.shape[1]), axis=1), dtype=float)


def profile(scores: np.ndarray, taus: np.ndarray = TAUS) -> np.ndarray:
    """The performance profile of each score matrix in the batch ``scores`` (resamples, runs, tasks): for each
    threshold tau, the share of runs x tasks scoring above it; (resamples, taus).

    >>> profile(np.array([[[0.2, 0.6]]]), np.array([0.0, 0.5, 1.0]))
    array([[1. , 0.5, 0. ]])
    """
    return np.asarray((scores[..., None] > taus).mean(axis=(1, 2)), dtype=float)


def _resamples(matrices: tuple[np.ndarray, ...], reps: int, rng: np.random.RandomState) -> list[np.ndarray]:
    """``reps`` stratified resamples of each matrix: its runs drawn with replacement within each task (column),
    independently per matrix; per resample the draws of the first matrix, then the second's (rliable's order)."""
    runs = {m.shape[0] for m in matrices}
    if len(runs) == 1:  # one call draws the same numbers as one call per resample and matrix
        n = runs.pop()
        flat = rng.choice(n, (reps, sum(m.size for m in matrices)), replace=True)
        bounds = np.cumsum([0, *(m.size for m in matrices)])
        rows = [flat[:, a:b].reshape(reps, *m.shape) for a, b, m in zip(bounds[:-1], bounds[1:], matrices)]
    else:
        draws = [[rng.choice(m.shape[0], m.shape, replace=True) for m in matrices] for _ in range(reps)]
        rows = [np.stack([d[i] for d in draws]) for i in range(len(matrices))]
    return [m[r, np.arange(m.shape[1])] for m, r in zip(matrices, rows)]


def stratified_bootstrap(
    samples: Mapping[Any, tuple[np.ndarray, ...]],
    statistic: Callable[..., np.ndarray],
    reps: int = REPS,
    seed: int = 0,
    size: float = 0.95,
) -> dict[Any, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per key: ``statistic`` of its (runs, tasks) score matrices, and the percentile interval (``size``) of its
    stratified bootstrap: each matrix's runs resampled with replacement within each task, independently per
    matrix, ``reps`` times. ``statistic`` takes batches (a leading resample axis) and returns one row per
    resample. Keys are resampled in order from one generator seeded ``seed``: the draws rliable 1.2 made
    under ``np.random.seed(seed)``, so that the recorded reports keep their numbers.

    :returns: ``{key: (point, lo, hi)}``, each a 1-D array.

    >>> est = stratified_bootstrap({"a": (np.array([[0.2], [0.4], [0.9]]),)}, iqm, reps=500)
    >>> point, lo, hi = est["a"]
    >>> float(point[0]), bool(lo[0] <= point[0] <= hi[0]), bool(0.2 <= lo[0] and hi[0] <= 0.9)
    (0.5, True, True)
    """
    rng = np.random.RandomState(seed)
    alpha = (1.0 - size) / 2
    out = {}
    for key, matrices in samples.items():
        point = np.asarray(statistic(*(m[None] for m in matrices)), dtype=float).reshape(-1)
        values = np.asarray(statistic(*_resamples(matrices, reps, rng)), dtype=float).reshape(reps, -1)
        lo, hi = np.percentile(values, [100 * alpha, 100 * (1.0 - alpha)], axis=0)
        out[key] = (point, lo, hi)
    return out


def iqm_table(scores: Mapping[str, np.ndarray], reps: int = REPS, seed: int = 0) -> pd.DataFrame:
    """Per group: the IQM of its scores with a stratified-bootstrap 95% interval, and its runs and tasks."""
    estimates = stratified_bootstrap({g: (m,) for g, m in scores.items()}, iqm, reps, seed)
    rows = [
        {
            "group": g,
            "runs": scores[g].shape[0],
            "tasks": scores[g].shape[1],
            "iqm": float(point[0]),
            "iqm_lo": float(lo[0]),
            "iqm_hi": float(hi[0]),
        }
        for g, (point, lo, hi) in estimates.items()
    ]
    return pd.DataFrame(rows).sort_values("iqm", ascending=False, kind="stable").reset_index(drop=True)


def improvement(
    scores: Mapping[str, np.ndarray], references: Mapping[str, str], reps: int = REPS, seed: int = 0
) -> pd.DataFrame:
    """P(group > reference) with a stratified-bootstrap 95% interval, for each ``group -> reference`` pair.

    ``resolved`` says whether the interval excludes 0.5 (no difference).
    """
    pairs = {(g, r): (scores[g], scores[r]) for g, r in references.items() if g in scores and r in scores}
    if not pairs:
        return pd.DataFrame(columns=["group", "reference", "probability", "lo", "hi", "resolved"])
    estimates = stratified_bootstrap(pairs, probability_of_improvement, reps, seed)
    rows = []
    for (g, r), (point, lo_, hi_) in estimates.items():
        lo, hi = float(lo_[0]), float(hi_[0])
        rows.append(
            {
                "group": g,
                "reference": r,
                "probability": float(point[0]),
                "lo": lo,
                "hi": hi,
                "resolved": bool(lo > 0.5 or hi < 0.5),
            }
        )
    return pd.DataFrame(rows)


def references(groups: Sequence[str], reference: str, key: str = "reward") -> dict[str, str]:
    """Each group's counterpart with ``key=reference`` in place of its own value, where one exists.

    >>> references(["reward=paper selector=paper", "reward=shaped selector=paper"], "shaped")
    {'reward=paper selector=paper': 'reward=shaped selector=paper'}
    """

    def swapped(group: str) -> str:
        parts = group.split()
        return " ".join(sorted(f"{key}={reference}" if p.startswith(f"{key}=") else p for p in parts))

    known = set(groups)
    out = {}
    for g in groups:
        other = swapped(g)
        if other != " ".join(sorted(g.split())) and other in known:
            out[g] = other
    return out


def profile_figure(
    scores: Mapping[str, np.ndarray], reps: int = REPS, tasks: str = "obstacle counts", score: str = "completion"
) -> Figure:
    """Performance profiles: the share of runs x ``tasks`` whose ``score`` exceeds tau, with 95% bands."""
    estimates = stratified_bootstrap({g: (m,) for g, m in scores.items()}, profile, reps)
    fig = Figure(figsize=(7, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for g, (curve, lo, hi) in estimates.items():
        ax.plot(TAUS, curve, label=g, lw=1.4)
        ax.fill_between(TAUS, lo, hi, alpha=0.2)
    ax.set_xlabel(f"{score} threshold tau")
    ax.set_ylabel(f"fraction of runs x {tasks} > tau")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    return fig


def to_markdown(iqm: pd.DataFrame, poi: Sequence[pd.DataFrame]) -> str:
    """The aggregate statistics as a report section."""
    lines = [
        "## Aggregate statistics (IQM, stratified bootstrap)",
        "",
        "Interquartile mean (IQM) of completion across training seeds and obstacle counts, with a",
        "stratified-bootstrap 95% interval; the probability that a run of one variant completes more than a",
        "run of the reference on the same obstacle count. A difference is resolved when that probability's",
        "interval excludes 0.5.",
        "",
        "| group | runs | tasks | IQM completion % |",
        "|---|---:|---:|---:|",
    ]
    for r in iqm.itertuples():
        lines.append(
            f"| {r.group} | {r.runs} | {r.tasks} | {100 * r.iqm:.1f} [{100 * r.iqm_lo:.1f}, {100 * r.iqm_hi:.1f}] |"
        )
    for table in poi:
        if table.empty:
            continue
        lines += ["", f"Probability of improvement over `{table['reference'].iloc[0]}` and its counterparts:", ""]
        lines += ["| group | reference | P(group > reference) | resolved |", "|---|---|---:|---|"]
        for r in table.sort_values("probability", ascending=False).itertuples():
            verdict = ("better" if r.lo > 0.5 else "worse") if r.resolved else "not resolved"
            lines.append(f"| {r.group} | {r.reference} | {r.probability:.2f} [{r.lo:.2f}, {r.hi:.2f}] | {verdict} |")
    return "\n".join(lines) + "\n"
