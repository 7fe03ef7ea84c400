"""Training: config -> envs -> model -> learn (checkpoints, periodic evaluation) -> save -> evaluate.

Everything is tracked in one MLflow run (:mod:`uavexp.tracking`). SIGINT and
SIGTERM stop training with a final checkpoint and the run marked KILLED; a run
can be resumed from its last checkpoint to the planned number of steps.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import pandas as pd
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import HumanOutputFormat, KVWriter, Logger
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from uavexp import figures, replays
from uavexp.agents.learned import load_model, make_model
from uavexp.config import ExperimentConfig
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.evaluate import evaluate, format_table, metrics, run_episodes, summarize

CHECKPOINT = "last.zip"


def set_threads(cfg: ExperimentConfig, parallel_jobs: int) -> int:
    """Torch threads: ``train.torch_threads`` or the cores divided among parallel jobs."""
    cores = os.cpu_count() or 1
    threads = cfg.train.torch_threads or max(1, cores // max(1, parallel_jobs))
    torch.set_num_threads(threads)
    return threads


def save_atomic(model: BaseAlgorithm, path: Path) -> None:
    """Write the zip beside ``path`` and rename it into place: a kill never leaves a truncated file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".zip", dir=path.parent, prefix=".tmp-")
    os.close(fd)
    try:
        model.save(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


class CheckpointCallback(BaseCallback):
    """Saves ``checkpoints/last.zip`` atomically every ``freq`` env steps and logs it to the run."""

    def __init__(self, directory: Path, freq: int) -> None:
        super().__init__()
        self.directory = directory
        self.freq = freq
        self._last = 0

    def save(self) -> Path:
        path = self.directory / CHECKPOINT
        save_atomic(self.model, path)
        mlflow.set_tag("uavexp.checkpoint_steps", str(self.model.num_timesteps))
        mlflow.log_artifact(str(path), artifact_path="checkpoints")
        self._last = self.model.num_timesteps
        return path

    def _on_step(self) -> bool:
        if self.freq and self.model.num_timesteps - self._last >= self.freq:
            self.save()
        return True


class PeriodicEvalCallback(BaseCallback):
    """Every ``freq`` env steps: completion on validation worlds (seeds apart from train and test)."""

    def __init__(self, cfg: ExperimentConfig, freq: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.freq = freq
        self._last = 0
        e = cfg.eval
        self.seeds = range(e.seed + e.episodes, e.seed + e.episodes + cfg.train.eval_episodes)

    def _on_step(self) -> bool:
        if self.freq and self.model.num_timesteps - self._last >= self.freq:
            self._last = self.model.num_timesteps
            df = run_episodes(self.model, self.cfg.sim(), self.cfg.world.n_obstacles, self.seeds)
            rates = {
                f"val/{o}_rate": float((df["outcome"] == o).mean())
                for o in ("success", "collision", "low_battery", "stuck")
            }
            mlflow.log_metrics(rates, step=self.model.num_timesteps)
        return True


@contextmanager
def interrupts_as_keyboard_interrupt() -> Iterator[None]:
    """SIGINT and SIGTERM raise KeyboardInterrupt for the duration.

    SIGINT too: a process started with SIGINT ignored (a launcher or a test
    runner may leave it so, and children inherit it) gets no KeyboardInterrupt
    from Python, and would train on instead of checkpointing and stopping.
    """

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def make_train_env(cfg: ExperimentConfig) -> VecMonitor:
    env = UAVNavVecEnv(cfg.train.n_envs, config=cfg.sim(), obstacle_counts=cfg.train.obstacles)
    seed_train_env(env, cfg)
    return VecMonitor(env)


def new_model(cfg: ExperimentConfig, env: VecEnv) -> BaseAlgorithm:
    """A fresh model of the recipe on ``env``, whose training worlds keep their seeds (see seed_train_env)."""
    model = make_model(cfg.algo, env, seed=cfg.seed)
    seed_train_env(env, cfg)
    return model


def seed_train_env(env: VecEnv, cfg: ExperimentConfig) -> None:
    """World i of training seed s: ``s*10000 + i``, below eval.seed (checked), so seeds train on disjoint worlds.

    Call it again after building the model: SB3's ``set_random_seed`` seeds the
    env with ``s + i``, which would make seed s+1's world i seed s's world i+1.
    """
    env.seed(cfg.seed * 10_000)


def evaluate_and_log(model: Any, cfg: ExperimentConfig, out_dir: Path, step: int | None = None) -> pd.DataFrame:
    """The full evaluation, logged: metrics, records, breakdown table, trajectories, replays. Returns the summary."""
    e = cfg.eval
    t0 = time.perf_counter()
    records = evaluate(
        model, cfg.sim(), e.obstacles, e.episodes, e.seed, e.batch_size, e.deterministic, shortest_paths=e.spl
    )
    wall = time.perf_counter() - t0
    summary = summarize(records)
    table = format_table(summary)
    mlflow.log_metrics({**metrics(summary), "eval/wall_time_s": wall}, step=step)
    out_dir.mkdir(parents=True, exist_ok=True)
    records.to_csv(out_dir / "episodes.csv", index=False)
    summary.to_csv(out_dir / "breakdown.csv", index=False)
    (out_dir / "breakdown.md").write_text(table + "\n")
    # The run page of the MLflow UI shows the description: the result without opening a file.
    mlflow.set_tag(
        "mlflow.note.content", f"Evaluation ({e.episodes} episodes per obstacle count, Wilson 95%):\n\n{table}\n"
    )
    for name in ("episodes.csv", "breakdown.csv", "breakdown.md"):
        mlflow.log_artifact(str(out_dir / name), artifact_path="eval")
    if e.trajectories:
        picks = records.groupby("obstacles", sort=True).head(max(1, e.trajectories // len(e.obstacles) + 1))
        picks = picks.head(e.trajectories)
        eps = [
            figures.replay(model, cfg.sim(), int(r.obstacles), int(r.episode_seed), e.deterministic)
            for r in picks.itertuples()
        ]
        mlflow.log_figure(figures.trajectories(eps), "figures/trajectories.png")
    replays.log_replays(model, cfg.sim(), records, cfg.render.episodes, out_dir / "replays", e.deterministic)
    return summary


class MLflowOutputFormat(KVWriter):
    """An SB3 logger output that sends every numeric value to the active MLflow run.

    It also keeps the history of ``keep`` keys (for the training-curve figures).
    """

    def __init__(self, keep: tuple[str, ...] = ("rollout/ep_rew_mean", "rollout/ep_len_mean")) -> None:
        self.keep = keep
        self.history: dict[str, list[tuple[int, float]]] = {k: [] for k in keep}

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        metrics = {}
        for key, value in key_values.items():
            excluded = key_excluded.get(key) or ()
            if isinstance(value, np.generic):
                value = value.item()
            if "mlflow" in excluded or isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            metrics[key] = float(value)
            if key in self.history:
                self.history[key].append((step, float(value)))
        if metrics:
            mlflow.log_metrics(metrics, step=step)

    def close(self) -> None:
        pass


def train(
    cfg: ExperimentConfig, out_dir: Path, run_id: str | None, parallel_jobs: int = 1
) -> tuple[BaseAlgorithm, pd.DataFrame]:
    """Train in the active MLflow run (resuming from its checkpoint when ``run_id`` has one), then evaluate."""
    threads = set_threads(cfg, parallel_jobs)
    mlflow.log_param("train.torch_threads_used", threads)
    env = make_train_env(cfg)
    ckpt_dir = out_dir / "checkpoints"
    resumed_from = None
    if run_id is not None:
        resumed_from = _fetch_checkpoint(run_id, ckpt_dir)
    mlflow.set_tag("uavexp.checkpoint_dir", str(ckpt_dir))
    if resumed_from is not None:
        model = load_model(resumed_from, env=env, algo=cfg.algo.name)
        print(f"resuming from {resumed_from} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        model = new_model(cfg, env)
    out = MLflowOutputFormat()
    bar = cfg.train.progress_bar and _has_progress_bar()
    # Without a progress bar (disabled, or no terminal), SB3's table is printed instead.
    model.set_logger(Logger(folder=None, output_formats=[out] if bar else [out, HumanOutputFormat(sys.stdout)]))
    checkpoint = CheckpointCallback(ckpt_dir, cfg.train.checkpoint_freq)
    callbacks = CallbackList([checkpoint, PeriodicEvalCallback(cfg, cfg.train.eval_freq)])
    remaining = cfg.train.timesteps - model.num_timesteps
    t0 = time.perf_counter()
    with interrupts_as_keyboard_interrupt():
        try:
            if remaining > 0:
                model.learn(
                    total_timesteps=remaining,
                    callback=callbacks,
                    reset_num_timesteps=resumed_from is None,
                    progress_bar=bar,
                )
        except KeyboardInterrupt:
            checkpoint.save()
            raise
    wall = time.perf_counter() - t0
    checkpoint.save()
    mlflow.log_metrics({"train/wall_time_s": wall, "train/steps_per_s": max(remaining, 0) / max(wall, 1e-9)})
    if out.history["rollout/ep_rew_mean"]:
        mlflow.log_figure(figures.training_curves(out.history), "figures/training_curves.png")
    model_path = out_dir / "model.zip"
    save_atomic(model, model_path)
    if cfg.tracking.log_model:
        mlflow.log_artifact(str(model_path), artifact_path="model")
    summary = evaluate_and_log(model, cfg, out_dir / "eval")
    env.close()
    return model, summary


def _has_progress_bar() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return sys.stderr.isatty()


def _fetch_checkpoint(run_id: str, ckpt_dir: Path) -> Path | None:
    """The run's last checkpoint: its local file when still there, else downloaded from its artifacts."""
    run = mlflow.get_run(run_id)
    local = run.data.tags.get("uavexp.checkpoint_dir")
    if local and (Path(local) / CHECKPOINT).is_file():
        return Path(local) / CHECKPOINT
    try:
        path = mlflow.artifacts.download_artifacts(
            run_id=run_id, artifact_path=f"checkpoints/{CHECKPOINT}", dst_path=str(ckpt_dir.parent / "downloaded")
        )
    except Exception:
        return None
    return Path(path)
