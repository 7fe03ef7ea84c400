"""The evaluation protocol of a run: every episode, its breakdown and figures, logged to the active run.

:func:`evaluate_and_log` is the last step of ``uavexp-train`` and the whole of
``uavexp-eval``: ``eval.episodes`` worlds for each of ``eval.obstacles`` (seeded
from ``eval.seed``), the per-episode records (``eval/episodes.csv``), the
breakdown with Wilson intervals (``eval/breakdown.csv`` and ``.md``, also the
run's description in the MLflow UI), the ``eval/...`` metrics, trajectory
figures and replays. It records through :mod:`uavexp.tracking` only.
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from uavexp import figures, replays, tracking
from uavexp.config import ExperimentConfig
from uavexp.evaluate import Policy, evaluate, format_table, metrics, summarize


def evaluate_and_log(model: Policy, cfg: ExperimentConfig, out_dir: Path, step: int | None = None) -> pd.DataFrame:
    """The full evaluation, logged: metrics, records, breakdown table, trajectories, replays. Returns the summary."""
    e = cfg.eval
    t0 = time.perf_counter()
    records = evaluate(
        model, cfg.sim(), e.obstacles, e.episodes, e.seed, e.batch_size, e.deterministic, shortest_paths=e.spl
    )
    wall = time.perf_counter() - t0
    summary = summarize(records)
    table = format_table(summary)
    tracking.log_metrics({**metrics(summary), "eval/wall_time_s": wall}, step=step)
    tracking.log_completion({int(r.obstacles): float(r.completion_rate) for r in summary.itertuples()})
    out_dir.mkdir(parents=True, exist_ok=True)
    records.to_csv(out_dir / "episodes.csv", index=False)
    summary.to_csv(out_dir / "breakdown.csv", index=False)
    (out_dir / "breakdown.md").write_text(table + "\n")
    # The run page of the MLflow UI shows the description: the result without opening a file.
    tracking.set_note(f"Evaluation ({e.episodes} episodes per obstacle count, Wilson 95%):\n\n{table}\n")
    for name in ("episodes.csv", "breakdown.csv", "breakdown.md"):
        tracking.log_artifact(out_dir / name, artifact_path="eval")
    if e.trajectories:
        picks = records.groupby("obstacles", sort=True).head(max(1, e.trajectories // len(e.obstacles) + 1))
        picks = picks.head(e.trajectories)
        eps = [
            figures.replay(model, cfg.sim(), int(r.obstacles), int(r.episode_seed), e.deterministic)
            for r in picks.itertuples()
        ]
        tracking.log_figure(figures.trajectories(eps), "figures/trajectories.png")
    t0 = time.perf_counter()
    files = replays.render_replays(model, cfg.sim(), records, cfg.render.episodes, out_dir / "replays", e.deterministic)
    for path in files:
        tracking.log_artifact(path, artifact_path="replays")
    if files:
        tracking.log_metrics({"eval/replays_wall_time_s": time.perf_counter() - t0})
    return summary
