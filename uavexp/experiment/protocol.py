"""The evaluation protocol of a run: every episode, its breakdown and figures, logged to the job's run.

:func:`evaluate_and_log` is the last step of ``uavexp-train`` and the whole of
``uavexp-eval``: ``eval.episodes`` worlds for each of ``eval.obstacles`` (seeded
from ``eval.seed``), the per-episode records (``eval/episodes.csv``), the
breakdown with Wilson intervals (``eval/breakdown.csv`` and ``.md``, also the
run's description in the MLflow UI), the ``eval/...`` metrics, trajectory
figures and replays. It is two steps: :func:`compute` (episodes, tables and
files on local disk; no MLflow, so that it can run in a process of its own
while the parent opens the store) and :func:`log` (the results to the job's
run, through the :class:`~uavexp.tracking.RunLogger` it is given).

Example (evaluated on 2 processes, the files under ``out``; nothing logged):
    >>> import tempfile
    >>> from pathlib import Path
    >>> from uavexp.agents import ClimbCruisePolicy
    >>> from uavexp.config import EvalConfig, ExperimentConfig, RenderConfig
    >>> cfg = ExperimentConfig(eval=EvalConfig(obstacles=[0], episodes=4, trajectories=0),
    ...                        render=RenderConfig(episodes=0))
    >>> out = compute(ClimbCruisePolicy(cfg.sim()), cfg, Path(tempfile.mkdtemp()), workers=2)
    >>> out.summary["episodes"].tolist(), sorted(out.files)
    ([4], ['eval'])
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from uavexp.config import ExperimentConfig
from uavexp.experiment import WORKER_MODULES
from uavexp.experiment.evaluate import Policy, evaluate
from uavexp.report.tables import format_table, metrics, summarize

if TYPE_CHECKING:
    from uavexp.agents.portable import PolicyRef
    from uavexp.report.flight import Flight
    from uavexp.runtime import Workers
    from uavexp.sim.config import SimConfig
    from uavexp.tracking import RunLogger


@dataclass
class Evaluation:
    """What :func:`compute` produced: the records, their summary and table, the wall times, and the files
    written, by the artifact folder they are logged under (``eval``, ``figures``, ``replays``)."""

    records: pd.DataFrame
    summary: pd.DataFrame
    table: str
    episodes: int
    wall_time_s: float
    replays_wall_time_s: float | None = None
    files: dict[str, list[Path]] = field(default_factory=dict)


#: The episodes that pay for one more process: a worker starts from a forkserver that imports torch, SB3 and
#: matplotlib again (about 2.5 s of CPU on the 2-core machine), about what 2000 guided episodes take in one process.
EPISODES_PER_WORKER = 1000


def worker_count(cfg: ExperimentConfig, cores: int) -> int:
    """The processes a job's evaluation of ``cfg.eval`` is spread over on its ``cores``: one per
    :data:`EPISODES_PER_WORKER` episodes, at most one per core; one for an evaluation too small to pay for
    starting workers.

    Example:
        >>> from uavexp.config import EvalConfig
        >>> [worker_count(ExperimentConfig(eval=EvalConfig(episodes=n)), cores=2) for n in (12, 1000)]
        [1, 2]
    """
    episodes = cfg.eval.episodes * len(cfg.eval.obstacles)
    return max(1, min(cores, episodes // EPISODES_PER_WORKER))


def compute(model: Policy | PolicyRef, cfg: ExperimentConfig, out_dir: Path, workers: int | Workers = 1) -> Evaluation:
    """The episodes of ``cfg.eval``, the tables, the trajectory figure and the replays, written under
    ``out_dir``; the episodes and the figures are spread over ``workers`` processes (a number, or a
    :class:`uavexp.runtime.Workers` the caller holds), with the same results as one."""
    # matplotlib: imported by the process that draws, not by log()'s
    from uavexp.agents.portable import PolicyRef, portable
    from uavexp.report import replays
    from uavexp.runtime import workers_of

    e = cfg.eval
    with workers_of(workers, WORKER_MODULES) as pool:
        policy = portable(model) if pool.n > 1 else model  # what the workers receive
        t0 = time.perf_counter()
        records = evaluate(
            policy,
            cfg.sim(),
            e.obstacles,
            e.episodes,
            e.seed,
            e.batch_size,
            e.deterministic,
            shortest_paths=e.spl,
            workers=pool,
        )
        wall = time.perf_counter() - t0
        summary = summarize(records)
        table = format_table(summary)
        out_dir.mkdir(parents=True, exist_ok=True)
        records.to_csv(out_dir / "episodes.csv", index=False)
        summary.to_csv(out_dir / "breakdown.csv", index=False)
        (out_dir / "breakdown.md").write_text(table + "\n")
        result = Evaluation(records, summary, table, e.episodes, wall)
        result.files["eval"] = [out_dir / name for name in ("episodes.csv", "breakdown.csv", "breakdown.md")]
        # The figures: the episodes flown again in one batch, then one job for the trajectories and one per
        # replay, balanced over the processes.
        t0 = time.perf_counter()
        traj = records.groupby("obstacles", sort=True).head(max(1, e.trajectories // len(e.obstacles) + 1))
        traj = traj.head(e.trajectories)
        picks = replays.select_episodes(records, cfg.render.episodes)
        episodes = [(int(r.obstacles), int(r.episode_seed)) for frame in (traj, picks) for r in frame.itertuples()]
        # One batch per obstacle count, the counts on the processes (the flights come back pickled: small).
        counts = sorted({n for n, _ in episodes}, reverse=True)
        groups = [[ep for ep in dict.fromkeys(episodes) if ep[0] == n] for n in counts]  # each episode flown once
        flown = pool.map(functools.partial(_fly_group, policy, cfg.sim(), e.deterministic), groups)
        by_episode = {(f.n_obstacles, f.seed): f for group in flown for f in group}
        flights = [by_episode[ep] for ep in episodes]
        traj_flights, replay_flights = flights[: len(traj)], flights[len(traj) :]
        path = out_dir / "figures" / "trajectories.png"
        jobs: list[tuple[str, Callable[[], list[Path]]]] = (
            [("figures", functools.partial(_draw_trajectories, traj_flights, path))] if traj_flights else []
        )
        jobs += [("replays", functools.partial(replays.write_replay, f, out_dir / "replays")) for f in replay_flights]
        for (folder, _), paths in zip(jobs, pool.map(_run, [job for _, job in jobs])):
            result.files.setdefault(folder, []).extend(paths)
        if replay_flights:
            result.replays_wall_time_s = time.perf_counter() - t0
        if isinstance(policy, PolicyRef) and policy is not model:
            policy.forget()  # this process's copy; the workers' end with them
    return result


def _fly_group(policy: Any, config: SimConfig, deterministic: bool, group: list[tuple[int, int]]) -> list[Flight]:
    from uavexp.agents.portable import PolicyRef
    from uavexp.experiment.flights import fly_many

    return fly_many(policy.load() if isinstance(policy, PolicyRef) else policy, config, group, deterministic)


def _draw_trajectories(flights: list[Flight], path: Path) -> list[Path]:
    from uavexp.report import figures

    path.parent.mkdir(parents=True, exist_ok=True)
    figures.trajectories([(f.sim, f.path, f.title) for f in flights]).savefig(path)
    return [path]


def _run(job: Callable[[], list[Path]]) -> list[Path]:
    return job()


def log(run: RunLogger, result: Evaluation, step: int | None = None) -> None:
    """Log ``result`` to the job's run ``run``: the ``eval/...`` metrics, the completion chart's values, the
    breakdown as the run's description, and every file under its folder."""
    extra = {"eval/wall_time_s": result.wall_time_s}
    run.log_metrics({**metrics(result.summary), **extra}, step=step)
    run.log_completion({int(r.obstacles): float(r.completion_rate) for r in result.summary.itertuples()})
    # The run page of the MLflow UI shows the description: the result without opening a file.
    run.set_note(f"Evaluation ({result.episodes} episodes per obstacle count, Wilson 95%):\n\n{result.table}\n")
    for folder, paths in result.files.items():
        for path in paths:
            run.log_artifact(path, artifact_path=folder)
    if result.replays_wall_time_s is not None:
        run.log_metrics({"eval/replays_wall_time_s": result.replays_wall_time_s})


def evaluate_and_log(
    run: RunLogger,
    model: Policy,
    cfg: ExperimentConfig,
    out_dir: Path,
    step: int | None = None,
    workers: int | Workers = 1,
) -> pd.DataFrame:
    """The full evaluation (:func:`compute`), logged to ``run`` (:func:`log`). Returns the summary."""
    result = compute(model, cfg, out_dir, workers)
    log(run, result, step)
    return result.summary
