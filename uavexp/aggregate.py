"""Aggregate statistics of runs across training seeds and obstacle counts, with rliable (Agarwal et al., 2021).

A group's scores are a matrix: one row per training seed, one column per task (an obstacle count of the
test protocol), each entry a run's completion rate there. rliable gives, with stratified-bootstrap 95%
intervals (runs resampled within each task):

- the interquartile mean (IQM) of a group's scores, the robust aggregate across seeds and tasks;
- the probability of improvement P(X > Y) of a group over a reference, the chance that a run of X beats a
  run of Y on a task, averaged over tasks; a difference is *resolved* when its interval excludes 0.5;
- the performance profile: the share of a group's runs whose completion exceeds each threshold tau.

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

import contextlib
import math
import warnings
from collections.abc import Iterator, Mapping, Sequence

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


#: Bootstrap resamples of every interval (rliable's default is 50,000; 2,000 keep a report within seconds).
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


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """rliable's bootstrap draws from numpy's global generator (whatever ``random_state`` it is given): seed
    it for the duration, then restore it; without arch's notice that its ``random_state`` will change."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=FutureWarning, module=r"arch\.")
            yield
    finally:
        np.random.set_state(state)


def iqm_table(scores: Mapping[str, np.ndarray], reps: int = REPS, seed: int = 0) -> pd.DataFrame:
    """Per group: the IQM of its scores with a stratified-bootstrap 95% interval, and its runs and tasks."""
    from rliable import library, metrics

    with _seeded(seed):
        point, interval = library.get_interval_estimates(
            dict(scores), lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps
        )
    rows = [
        {
            "group": g,
            "runs": scores[g].shape[0],
            "tasks": scores[g].shape[1],
            "iqm": float(point[g][0]),
            "iqm_lo": float(interval[g][0][0]),
            "iqm_hi": float(interval[g][1][0]),
        }
        for g in scores
    ]
    return pd.DataFrame(rows).sort_values("iqm", ascending=False, kind="stable").reset_index(drop=True)


def improvement(
    scores: Mapping[str, np.ndarray], references: Mapping[str, str], reps: int = REPS, seed: int = 0
) -> pd.DataFrame:
    """P(group > reference) with a stratified-bootstrap 95% interval, for each ``group -> reference`` pair.

    ``resolved`` says whether the interval excludes 0.5 (no difference).
    """
    from rliable import library, metrics

    pairs = {f"{g}\t{r}": (scores[g], scores[r]) for g, r in references.items() if g in scores and r in scores}
    if not pairs:
        return pd.DataFrame(columns=["group", "reference", "probability", "lo", "hi", "resolved"])
    with _seeded(seed):
        point, interval = library.get_interval_estimates(pairs, metrics.probability_of_improvement, reps=reps)
    rows = []
    for key in pairs:
        g, r = key.split("\t")
        lo, hi = (float(v) for v in np.ravel(interval[key]))
        rows.append(
            {
                "group": g,
                "reference": r,
                "probability": float(np.ravel(point[key])[0]),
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


def profile_figure(scores: Mapping[str, np.ndarray], reps: int = REPS) -> Figure:
    """Performance profiles: the share of runs x tasks whose completion exceeds tau, with 95% bands."""
    from rliable import library

    with _seeded(0):
        profiles, bands = library.create_performance_profile(dict(scores), TAUS, reps=reps)
    fig = Figure(figsize=(7, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for g in scores:
        ax.plot(TAUS, profiles[g], label=g, lw=1.4)
        ax.fill_between(TAUS, bands[g][0], bands[g][1], alpha=0.2)
    ax.set_xlabel("completion threshold tau")
    ax.set_ylabel("fraction of runs x obstacle counts > tau")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    return fig


def to_markdown(iqm: pd.DataFrame, poi: Sequence[pd.DataFrame]) -> str:
    """The aggregate statistics as a report section."""
    lines = [
        "## Aggregate statistics (rliable)",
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
