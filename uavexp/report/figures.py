"""Figures: training curves (the paper's Fig. 4), trajectory top views (Fig. 5) and episodes flown again.

Example:
    >>> fig = training_curves({"rollout/ep_rew_mean": [(0, -5.0), (100, 3.0)],
    ...                        "rollout/ep_len_mean": [(0, 50.0), (100, 40.0)]})
    >>> len(fig.axes)
    2
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from uavexp.envs.render import draw_top_view
from uavexp.sim.core import BatchSim


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def training_curves(history: dict[str, list[tuple[int, float]]]) -> Figure:
    """(a) mean episode reward and (b) mean episode length against env steps."""
    fig = _figure(10, 4)
    for ax, (key, label) in zip(
        fig.subplots(1, 2),
        [("rollout/ep_rew_mean", "mean episode reward"), ("rollout/ep_len_mean", "mean episode length")],
    ):
        points = history.get(key, [])
        if points:
            steps, values = zip(*points)
            ax.plot(steps, values, color="tab:blue")
        ax.set_xlabel("env steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def trajectories(episodes: Sequence[tuple[BatchSim, np.ndarray, str]]) -> Figure:
    """Top views of finished episodes: (sim holding the world, (T, 3) path, title) each."""
    n = max(1, len(episodes))
    cols = min(2, n)
    rows = (n + cols - 1) // cols
    fig = _figure(6 * cols, 6.4 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, (sim, path, title) in zip(axes, episodes):
        draw_top_view(ax, sim, 0, path)
        ax.set_title(title, fontsize=9)
    for ax in axes[len(episodes) :]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def learning_curves(curves: dict[str, dict[str, list[list[tuple[int, float]]]]]) -> Figure:
    """Learning curves, one panel per metric: per group the mean across its seeds against env steps, with a
    band of the 95% Student-t interval across seeds (none for one seed).

    :param curves: metric title -> group -> one ``(step, value)`` history per seed.
    """
    from scipy.stats import t as student

    fig = _figure(4.2 * max(1, len(curves)), 3.8)
    for k, (title, groups) in enumerate(curves.items()):
        ax = fig.add_subplot(1, max(1, len(curves)), k + 1)
        for group, runs in groups.items():
            steps = sorted({s for run in runs for s, _ in run})
            if not steps:
                continue
            table = np.full((len(runs), len(steps)), np.nan)
            index = {s: i for i, s in enumerate(steps)}
            for r, run in enumerate(runs):
                for s, v in run:
                    table[r, index[s]] = v
            n = np.sum(~np.isnan(table), axis=0)
            mean = np.nanmean(table, axis=0)
            ax.plot(steps, mean, lw=1.3, label=group)
            if len(runs) > 1:
                sd = np.nanstd(table, axis=0, ddof=1)
                quantile = np.where(n > 1, student.ppf(0.975, np.maximum(n - 1, 1)), np.nan)
                half = quantile * sd / np.sqrt(np.maximum(n, 1))
                low, high = mean - half, mean + half
                if np.nanmin(table) >= 0 and np.nanmax(table) <= 1:  # a rate: its band stays in [0, 1]
                    low, high = np.clip(low, 0, 1), np.clip(high, 0, 1)
                ax.fill_between(steps, low, high, alpha=0.2)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        if k == 0:
            ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    return fig
