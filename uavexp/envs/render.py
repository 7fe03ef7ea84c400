"""Top view of a world in the style of the paper's Fig. 2 and Fig. 5.

Obstacles are blue rectangles labelled with their heights, the target green,
the charging station purple, the start red, the UAV black with its altitude,
and the path flown so far.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from uavexp.sim.core import BatchSim


def draw_top_view(ax: Axes, sim: BatchSim, i: int, path: np.ndarray | None = None) -> None:
    """Draw world ``i`` of ``sim`` (and an optional (T, 3) path) on ``ax``."""
    w = sim.world
    scenario = sim.scenario(i)
    for x, y, lx, wy, h in scenario.obstacles:
        ax.add_patch(Rectangle((x, y), lx, wy, facecolor="#4a78c8", edgecolor="#1f3f7a", alpha=0.8))
        ax.text(x + lx / 2, y + wy / 2, f"{h:.0f}", ha="center", va="center", fontsize=8, color="white")
    r = max(w.goal_radius_m, w.size_m / 80)
    # matplotlib's stubs type the points tuple[float, float]; it takes any (x, y) pair, these array rows too.
    target, cs = cast(tuple[float, float], sim.target[i, :2]), cast(tuple[float, float], sim.cs[i, :2])
    ax.add_patch(Circle(target, r, color="green", label=f"target (z={sim.target[i, 2]:.0f})"))
    ax.add_patch(Circle(cs, r, color="purple", label=f"charging station (z={sim.cs[i, 2]:.0f})"))
    for other in scenario.charging_stations:  # the others of several (multi_cs), paler
        if not np.array_equal(other, sim.cs[i]):
            ax.add_patch(Circle(cast(tuple[float, float], other[:2]), r, color="purple", alpha=0.4))
    if path is not None and len(path):
        ax.plot(path[:, 0], path[:, 1], color="black", lw=1.2, label="path")
        ax.add_patch(Circle(cast(tuple[float, float], path[0, :2]), r * 0.8, color="red", label="start"))
    ax.plot(*sim.pos[i, :2], marker="^", color="black", ms=8)
    pos = cast(tuple[float, float], sim.pos[i, :2])
    ax.annotate(f"z={sim.pos[i, 2]:.0f} m", pos, textcoords="offset points", xytext=(6, 6), fontsize=8)
    ax.set_xlim(0, w.size_m)
    ax.set_ylim(0, w.size_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    battery = sim.battery_j[i] / sim.energy.capacity_j
    task = "target" if sim.task_target[i] else "charge"
    ax.set_title(f"step {int(sim.steps[i])}  battery {battery:.0%}  task {task}", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=7, frameon=False)


def render_top_view(sim: BatchSim, i: int, path: np.ndarray | None = None, size_px: int = 600) -> np.ndarray:
    """The top view as an (H, W, 3) uint8 RGB array."""
    dpi = 100
    fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_top_view(ax, sim, i, path)
    fig.tight_layout()
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return rgba[..., :3].copy()
