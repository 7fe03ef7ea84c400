"""Training: config -> envs -> model -> learn (checkpoints, periodic evaluation) -> save -> evaluate.

Everything is recorded in the job's run through its :class:`~uavexp.tracking.RunLogger`, passed in (to
:func:`train`, its callbacks and SB3's logger output); the
final evaluation is :func:`uavexp.experiment.protocol.evaluate_and_log` (on the job's cores). SIGINT and
SIGTERM stop training with a final checkpoint (the caller marks the run
KILLED); a run can be resumed from its last checkpoint to the planned number
of steps.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EveryNTimesteps
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from uavexp import tracking
from uavexp.agents import ClimbCruisePolicy
from uavexp.agents.imitation import CriticFirst, Demonstrations, KeepImitating, clone, demonstrate
from uavexp.agents.learned import load_model, make_model
from uavexp.config import ExperimentConfig
from uavexp.envs.mixture import MixtureVecEnv
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.experiment import WORKER_MODULES
from uavexp.experiment.evaluate import run_episodes
from uavexp.experiment.protocol import evaluate_and_log, worker_count
from uavexp.report import figures
from uavexp.report.tables import OUTCOME_NAMES
from uavexp.runtime import interrupts_as_keyboard_interrupt, prestart, set_threads
from uavexp.tracking.sb3 import MLflowOutputFormat

if TYPE_CHECKING:
    from uavexp.tracking import Client, RunLogger

CHECKPOINT = "last.zip"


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


class Checkpoint(BaseCallback):
    """Saves ``checkpoints/last.zip`` atomically and logs it to ``run``, on each call of its ``on_step``
    (:func:`every` calls it every ``train.checkpoint_freq`` env steps), and by :meth:`save`."""

    def __init__(self, directory: Path, run: RunLogger) -> None:
        super().__init__()
        self.directory, self.run = directory, run

    def save(self) -> Path:
        path = self.directory / CHECKPOINT
        save_atomic(self.model, path)
        self.run.set_tags({"uavexp.checkpoint_steps": str(self.model.num_timesteps)})
        self.run.log_artifact(path, artifact_path="checkpoints")
        return path

    def _on_step(self) -> bool:
        self.save()
        return True


class ValidationRates(BaseCallback):
    """On each call of its ``on_step``: the outcome rates of ``train.eval_episodes`` validation worlds (seeds
    after the test protocol's, apart from train and test) for each of ``eval.obstacles``, as
    ``val/obstacles_{N}/{outcome}_rate``, and at ``world.n_obstacles`` as ``val/{outcome}_rate``; the
    learning curves of the report (:func:`uavexp.report.figures.learning_curves`) read them; logged to ``run``."""

    def __init__(self, cfg: ExperimentConfig, run: RunLogger) -> None:
        super().__init__()
        self.cfg, self.run = cfg, run
        e = cfg.eval
        self.seeds = range(e.seed + e.episodes, e.seed + e.episodes + cfg.train.eval_episodes)
        self.counts = sorted({*e.obstacles, cfg.world.n_obstacles})

    def _on_step(self) -> bool:
        rates: dict[str, float] = {}
        for n in self.counts:
            df = run_episodes(self.model, self.cfg.sim(), n, self.seeds)
            of_n = {o: float((df["outcome"] == o).mean()) for o in OUTCOME_NAMES}
            if n in self.cfg.eval.obstacles:
                rates.update({f"val/obstacles_{n}/{o}_rate": r for o, r in of_n.items()})
            if n == self.cfg.world.n_obstacles:
                rates.update({f"val/{o}_rate": r for o, r in of_n.items()})
        self.run.log_metrics(rates, step=self.model.num_timesteps)
        return True


class ProgressLines(KVWriter):
    """One line of SB3's training values every ``every`` env steps, for logs without a terminal (where a
    progress bar cannot draw and SB3's table would print some 40 lines per rollout).

    Example:
        >>> out = ProgressLines(every=100, total=300)
        >>> out.write({"time/total_timesteps": 128, "time/fps": 5000, "rollout/ep_rew_mean": 12.5}, {}, 128)
        train 128/300 steps  43% | 5,000 steps/s | ep_rew_mean 12.5
        >>> out.write({"time/total_timesteps": 192}, {}, 192)  # the next line is due at 200 steps
    """

    #: What a line shows of SB3's values, in order, with its format.
    SHOWN = (
        ("time/fps", "{:,.0f} steps/s"),
        ("rollout/ep_rew_mean", "ep_rew_mean {:.1f}"),
        ("rollout/ep_len_mean", "ep_len_mean {:.0f}"),
        ("train/approx_kl", "approx_kl {:.4f}"),
        ("train/value_loss", "value_loss {:.3g}"),
    )

    def __init__(self, every: int, total: int, stream: Any = None) -> None:
        self.every, self.total, self.stream = every, total, stream
        self._next = every

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        if step < self._next:
            return
        self._next = (step // self.every + 1) * self.every
        width = len(f"{self.total:,}")
        head = f"train {step:>{width},}/{self.total:,} steps {min(1.0, step / max(self.total, 1)):>4.0%}"
        cells = [fmt.format(key_values[k]) for k, fmt in self.SHOWN if isinstance(key_values.get(k), (int, float))]
        print(" | ".join([head, *cells]), file=self.stream or sys.stdout, flush=True)

    def close(self) -> None:
        pass


def every(n_steps: int, callback: BaseCallback) -> list[BaseCallback]:
    """``callback`` every ``n_steps`` env steps (SB3's ``EveryNTimesteps``); none when ``n_steps`` is 0."""
    return [EveryNTimesteps(n_steps, callback)] if n_steps else []


def make_train_env(cfg: ExperimentConfig) -> VecMonitor:
    """The training batch: ``train.n_envs`` worlds of ``world``, or of the mixture ``train.worlds`` (less
    ``train.leave_out``)."""
    env: VecEnv
    if cfg.train.worlds:
        env = MixtureVecEnv(cfg.train.n_envs, cfg.train.families, cfg.sim())
    else:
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


def train(
    cfg: ExperimentConfig,
    out_dir: Path,
    client: Client,
    run: RunLogger,
    resume: str | None = None,
    parallel_jobs: int = 1,
) -> tuple[BaseAlgorithm, pd.DataFrame]:
    """Train in the job's run ``run``, then evaluate it with the protocol; the model and the evaluation summary.

    :param client: the run's store (:func:`uavexp.tracking.connect`).
    :param run: what logs to the job's run (:func:`uavexp.tracking.open_run`, :func:`uavexp.tracking.resume_run`);
        the caller ends it.
    :param resume: the run's id when it continues from its last checkpoint (if it has one).
    :param parallel_jobs: jobs sharing this machine's cores (torch threads: ``train.torch_threads`` or a share).
    """
    threads = set_threads(cfg.train.torch_threads, parallel_jobs)
    workers = worker_count(cfg, threads)  # the final evaluation's processes, on the job's cores
    if workers > 1:
        prestart(WORKER_MODULES)  # its workers, ready when training ends
    run.log_params({"train.torch_threads_used": threads})
    env = make_train_env(cfg)
    ckpt_dir = out_dir / "checkpoints"
    resumed_from = _fetch_checkpoint(client, resume, ckpt_dir) if resume is not None else None
    run.set_tags({"uavexp.checkpoint_dir": str(ckpt_dir)})
    if resumed_from is not None:
        model = load_model(resumed_from, env=env, algo=cfg.algo.name)
        print(f"resuming from {resumed_from} at {model.num_timesteps} steps", file=sys.stderr)
    else:
        model = new_model(cfg, env)
    demos = None
    if cfg.train.warm_start != "none" and resumed_from is None:
        demos = _warm_start(cfg, model, env, run)
    elif cfg.train.warm_start != "none" and cfg.train.warm_start_keep_steps:  # the same flights, for the pull
        demos = _teacher_flights(cfg, model, env)
    out = MLflowOutputFormat(run)
    bar = cfg.train.progress_bar and _has_progress_bar()
    # Without a progress bar (disabled, or no terminal): a line every train.log_every steps.
    lines = [] if bar or not cfg.train.log_every else [ProgressLines(cfg.train.log_every, cfg.train.timesteps)]
    model.set_logger(Logger(folder=None, output_formats=[out, *lines]))
    checkpoint = Checkpoint(ckpt_dir, run)
    hooks = [*every(cfg.train.checkpoint_freq, checkpoint), *every(cfg.train.eval_freq, ValidationRates(cfg, run))]
    if cfg.train.warm_start != "none" and cfg.train.warm_start_critic_steps:
        hooks.append(CriticFirst(cfg.train.warm_start_critic_steps))
    if demos is not None and cfg.train.warm_start_keep_steps:
        hooks.append(KeepImitating(demos, cfg.train.warm_start_keep_steps, batches=8, seed=cfg.seed))
    callbacks = CallbackList(hooks)
    remaining = cfg.train.timesteps - warm_start_steps(cfg) - model.num_timesteps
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
            checkpoint.init_callback(model)
            checkpoint.save()
            raise
    wall = time.perf_counter() - t0
    checkpoint.init_callback(model)
    checkpoint.save()
    run.log_metrics({"train/wall_time_s": wall, "train/steps_per_s": max(remaining, 0) / max(wall, 1e-9)})
    if out.history["rollout/ep_rew_mean"]:
        run.log_figure(figures.training_curves(out.history), "figures/training_curves.png")
    model_path = out_dir / "model.zip"
    save_atomic(model, model_path)
    if cfg.tracking.log_model:
        run.log_artifact(model_path, artifact_path="model")
        _log_policy_model(run, cfg, model_path)
    summary = evaluate_and_log(run, model, cfg, out_dir / "eval", workers=workers)
    env.close()
    return model, summary


def warm_start_steps(cfg: ExperimentConfig) -> int:
    """The env steps of ``cfg``'s warm start (0 without one): what the teacher flies, ``train.warm_start_steps``
    rounded down to whole steps of the batch; they count in ``train.timesteps``.

    >>> from uavexp import api
    >>> warm_start_steps(api.config(["train.warm_start=heuristic", "train.warm_start_steps=1000", "train.n_envs=64"]))
    960
    """
    if cfg.train.warm_start == "none":
        return 0
    return cfg.train.warm_start_steps // cfg.train.n_envs * cfg.train.n_envs


def _teacher_flights(cfg: ExperimentConfig, model: BaseAlgorithm, env: VecEnv) -> Demonstrations:
    """The warm start's teacher flying its steps of the training worlds from their first reset (the same
    flights every time), the worlds seeded again after them, as for a fresh model."""
    gamma = float(getattr(model, "gamma", 0.99))
    demos = demonstrate(env, ClimbCruisePolicy(cfg.sim()), warm_start_steps(cfg), gamma)
    seed_train_env(env, cfg)
    return demos


def _warm_start(cfg: ExperimentConfig, model: BaseAlgorithm, env: VecEnv, run: RunLogger) -> Demonstrations:
    """The warm start of ``train.warm_start`` (:func:`uavexp.agents.imitation.clone` on the teacher's
    flights), its measurements logged as ``warm_start/*``; the flights, returned, serve
    :class:`uavexp.agents.imitation.KeepImitating`."""
    t0 = time.perf_counter()
    demos = _teacher_flights(cfg, model, env)
    stats = clone(model, demos, epochs=cfg.train.warm_start_epochs, seed=cfg.seed)
    stats = {**stats, "steps": float(warm_start_steps(cfg)), "wall_time_s": time.perf_counter() - t0}
    run.log_metrics({f"warm_start/{k}": v for k, v in stats.items()})
    return demos


def _log_policy_model(run: RunLogger, cfg: ExperimentConfig, model_path: Path) -> None:
    """The trained policy as ``run``'s MLflow model ``policy`` (:mod:`uavexp.tracking.models`), with a few
    observations of the test protocol's first worlds giving its signature."""
    env = UAVNavVecEnv(4, config=cfg.sim())
    env.seed(cfg.eval.seed)
    observations = env.reset()
    env.close()
    run.log_policy_model(model_path, observations)


def _has_progress_bar() -> bool:
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        return False
    return sys.stderr.isatty()


def _fetch_checkpoint(client: Client, run_id: str, ckpt_dir: Path) -> Path | None:
    """The run's last checkpoint: its local file when still there, else downloaded from its artifacts."""
    local = tracking.get_run(client, run_id).tags.get("uavexp.checkpoint_dir")
    if local and (Path(local) / CHECKPOINT).is_file():
        return Path(local) / CHECKPOINT
    try:
        return tracking.download(client, run_id, f"checkpoints/{CHECKPOINT}", ckpt_dir.parent / "downloaded")
    except ValueError:
        return None
