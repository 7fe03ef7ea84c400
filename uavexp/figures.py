"""Figures: training curves (the paper's Fig. 4) and trajectory top views (Fig. 5).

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
from uavexp.sim.core import OUTCOMES, BatchSim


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


def replay(policy, config, n_obstacles: int, seed: int, deterministic: bool = True) -> tuple[BatchSim, np.ndarray, str]:
    """Fly episode ``seed`` again in a single world, recording the path."""
    import dataclasses

    from gymnasium.utils import seeding

    cfg = dataclasses.replace(config, world=dataclasses.replace(config.world, n_obstacles=n_obstacles))
    sim = BatchSim(cfg, 1)
    obs = sim.reset_worlds([0], rngs=[seeding.np_random(seed)[0]])
    if getattr(policy, "needs_world", False):
        policy.start(sim, [0])
    path = [sim.pos[0].copy()]
    while True:
        action, _ = policy.predict(obs, deterministic=deterministic)
        res = sim.step(np.asarray(action).reshape(1))
        obs = res.obs
        path.append(sim.pos[0].copy())
        if res.terminated[0] or res.truncated[0]:
            break
    outcome = OUTCOMES[int(res.outcome[0])]
    return sim, np.array(path), f"{n_obstacles} obstacles, seed {seed}: {outcome}, {int(sim.steps[0])} steps"
