"""Episode replays: a few evaluation episodes flown again, as an animated top view (GIF) and a 3D plot (PNG).

Per obstacle count, :func:`select_episodes` picks ``k`` episodes of the records:
the first success and the first episode of every failure cause that occurred,
then more in seed order, alternating successes and failures, up to ``k`` (so at
most ``k`` + the number of causes). Each is flown again alone
(:func:`uavexp.experiment.flights.fly_many`; a seed fixes its world, and a deterministic
policy its flight) and rendered by :func:`render_replays`, as files named
``obstacles_{N}-seed_{S}-{outcome}.gif|png`` (:mod:`uavexp.experiment.protocol` logs them
under ``replays/`` of a run).

Example:
    >>> import pandas as pd
    >>> recs = pd.DataFrame({"obstacles": [5] * 4, "episode_seed": [1, 2, 3, 4],
    ...                      "outcome": ["success", "success", "stuck", "collision"]})
    >>> select_episodes(recs, 1)["episode_seed"].tolist()
    [1, 3, 4]
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import cast

import numpy as np
import pandas as pd
from matplotlib import font_manager
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Annotation
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from PIL import Image, ImageDraw, ImageFont

from uavexp.envs.render import draw_top_view
from uavexp.report.figures import _figure
from uavexp.report.flight import Flight
from uavexp.report.tables import OUTCOME_NAMES

#: Frames of a GIF at most (the path is subsampled; the last frame is always the end).
MAX_FRAMES = 30
#: The GIF's subplot margins: what ``tight_layout`` gives these figures (fixed: it cost a third of a GIF).
GIF_MARGINS = {"left": 0.186, "right": 0.925, "bottom": 0.129, "top": 0.968}
FAILURES = tuple(o for o in OUTCOME_NAMES if o != "success")


def select_episodes(records: pd.DataFrame, k: int) -> pd.DataFrame:
    """Per obstacle count: ``k`` episodes, the first success and the first of each failure cause among them."""
    if k <= 0 or records.empty:
        return records.iloc[0:0]
    picks = []
    for _, group in records.sort_values(["obstacles", "episode_seed"], kind="stable").groupby("obstacles", sort=True):
        chosen = [
            group.index[group["outcome"] == o][0] for o in ("success", *FAILURES) if (group["outcome"] == o).any()
        ]
        rest = {
            True: [i for i in group.index[group["outcome"] == "success"] if i not in chosen],
            False: [i for i in group.index[group["outcome"] != "success"] if i not in chosen],
        }
        while len(chosen) < k and (rest[True] or rest[False]):
            n_success = sum(group.at[i, "outcome"] == "success" for i in chosen)
            want_success = n_success < len(chosen) - n_success  # the kind that is short, failures on ties
            kind = want_success if rest[want_success] else not want_success
            chosen.append(rest[kind].pop(0))
        picks.append(group.loc[sorted(chosen, key=lambda i: group.at[i, "episode_seed"])])
    return pd.concat(picks)


def frame_steps(steps: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Steps 0..``steps`` shown as frames: all when few, else evenly spaced, first and last included."""
    return np.unique(np.linspace(0, steps, min(steps + 1, max_frames)).round().astype(int))


def _frame_status(f: Flight, t: int) -> str:
    """The title's second line at step ``t``: step, battery, task (and the outcome on the last frame)."""
    task = "target" if f.task_target[t] else "charge"
    status = f"step {t}  battery {f.battery[t]:.0%}  task {task}"
    return status + (f"  → {f.outcome}" if t == f.steps else "")


@functools.lru_cache(maxsize=8)
def _font(size_px: int) -> ImageFont.FreeTypeFont:
    """matplotlib's default font (DejaVu Sans, shipped with it) at ``size_px`` pixels, for PIL to draw with."""
    return ImageFont.truetype(font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans")), size_px)


def write_gif(f: Flight, path: Path, max_frames: int = MAX_FRAMES, size_in: float = 4.2, dpi: int = 72) -> Path:
    """The animated top view: the world as :func:`uavexp.envs.render.draw_top_view` draws it, the path so far.

    matplotlib draws the world once; each frame redraws only the path and the UAV marker over it (blitting),
    and PIL writes the frame's text (the title's status line, the altitude label): matplotlib's text layout
    per frame cost two thirds of a GIF's time (BENCHMARKS.md, "uavexp-eval with its defaults").
    """
    fig = _figure(size_in, size_in * 1.2)
    fig.set_dpi(dpi)
    ax = fig.add_subplot()
    draw_top_view(ax, f.sim, 0, f.path[:1])
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7, frameon=False)  # fits the width
    # The title's first line is the same on every frame; its second line, left blank here, is PIL's.
    ax.set_title(f"{f.n_obstacles} obstacles, seed {f.seed}\n", fontsize=8)
    fig.subplots_adjust(**GIF_MARGINS)
    # draw_top_view's artists that move: the path line and the UAV marker; its altitude label is PIL's.
    line = next(a for a in ax.lines if a.get_label() == "path")
    uav = ax.lines[-1]
    label = [t for t in ax.texts if isinstance(t, Annotation)][-1]
    label.set_visible(False)
    for artist in (line, uav):
        artist.set_animated(True)
    canvas = cast(FigureCanvasAgg, fig.canvas)  # _figure's canvas (matplotlib types it FigureCanvasBase)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    width, height = canvas.get_width_height()
    title_box = ax.title.get_window_extent()
    # The blank second line's centre, in PIL's pixels (origin top left; matplotlib's is bottom left).
    status_xy = ((title_box.x0 + title_box.x1) / 2, height - (title_box.y0 + title_box.height / 4))
    font = _font(round(8 * dpi / 72))
    offset = np.array([6, -6]) * dpi / 72  # the label's offset of 6 points right and up, in PIL's pixels
    frames = []
    for t in frame_steps(f.steps, max_frames):
        line.set_data(f.path[: t + 1, 0], f.path[: t + 1, 1])
        uav.set_data([f.path[t, 0]], [f.path[t, 1]])
        canvas.restore_region(background)
        ax.draw_artist(line)
        ax.draw_artist(uav)
        im = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
        draw = ImageDraw.Draw(im)
        draw.text(status_xy, _frame_status(f, int(t)), fill="black", font=font, anchor="mm")
        ux, uy = ax.transData.transform(f.path[t, :2])
        altitude = f"z={f.path[t, 2]:.0f} m"
        if ux + offset[0] + font.getlength(altitude) <= width:  # right of the UAV, else left of it
            draw.text((ux + offset[0], height - uy + offset[1]), altitude, fill="black", font=font, anchor="ld")
        else:
            draw.text((ux - offset[0], height - uy + offset[1]), altitude, fill="black", font=font, anchor="rd")
        frames.append(im)
    # One palette, of the last frame (which holds every colour), for all: small and fast to map.
    palette = frames[-1].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    frames = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in frames]
    # 100 ms a frame, the last one held for 2 s.
    durations = [100] * (len(frames) - 1) + [2000]
    frames[0].save(
        path, format="GIF", save_all=True, append_images=frames[1:], duration=durations, loop=0, optimize=False
    )
    return path


def _box_faces(x: float, y: float, lx: float, wy: float, h: float) -> list[np.ndarray]:
    c = np.array([[x, y, 0], [x + lx, y, 0], [x + lx, y + wy, 0], [x, y + wy, 0]], dtype=float)
    top = c + np.array([0.0, 0.0, h])
    sides = [np.array([c[j], c[(j + 1) % 4], top[(j + 1) % 4], top[j]]) for j in range(4)]
    return [top, *sides]


def write_3d(f: Flight, path: Path, dpi: int = 80) -> Path:
    """The 3D trajectory with the boxes, start (red), charging station (purple) and target (green)."""
    sim, w = f.sim, f.sim.world
    fig = _figure(6, 5)
    ax = fig.add_subplot(projection="3d")
    faces = [face for box in sim.scenario(0).obstacles for face in _box_faces(*box)]
    if faces:
        ax.add_collection3d(Poly3DCollection(faces, facecolor="#4a78c8", edgecolor="#1f3f7a", alpha=0.35, lw=0.3))
    ax.plot(f.path[:, 0], f.path[:, 1], f.path[:, 2], color="black", lw=1.2, label="path")
    # Markers as lines of one point: a 3D scatter costs several times as much to build and draw.
    points = (
        (f.path[0], "red", "o", "start"),
        (sim.cs[0], "purple", "o", "charging station"),
        (sim.target[0], "green", "o", "target"),
        (f.path[-1], "black", "^", f"end: {f.outcome}"),
    )
    for other in sim.scenario(0).charging_stations:  # the others of several (multi_cs)
        if not np.array_equal(other, sim.cs[0]):
            ax.plot([other[0]], [other[1]], [other[2]], color="purple", marker="o", ms=4, alpha=0.4, linestyle="none")
    for point, color, marker, name in points:
        ax.plot(*([v] for v in point), color=color, marker=marker, ms=5.5, linestyle="none", label=name)
    ax.set_xlim(0, w.size_m)
    ax.set_ylim(0, w.size_m)
    ax.set_zlim(0, w.h_max_m)
    ax.set_box_aspect((1, 1, 0.4))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f.title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7, frameon=False)
    fig.savefig(path, dpi=dpi)
    return path


def write_replay(f: Flight, out_dir: Path) -> list[Path]:
    """The replay files of flight ``f`` in ``out_dir``: ``obstacles_{N}-seed_{S}-{outcome}.gif`` and ``.png``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"obstacles_{f.n_obstacles}-seed_{f.seed}-{f.outcome}"
    return [write_gif(f, out_dir / f"{stem}.gif"), write_3d(f, out_dir / f"{stem}.png")]
