"""The jobs of ``uavexp-train`` and ``uavexp-eval``, and the typed job context they run in.

A job's Hydra context (output directory, chosen groups, overrides, whether it is one job of a sweep and how
many run beside it) is read once into a :class:`Job`, by the command line from Hydra or by the Python API from
its composed config, and passed down. The job opens its tagged run (:func:`uavexp.tracking.open_run`) into the
:class:`JobRun` its entry point gave it, and hands the typed config and the run's
:class:`~uavexp.tracking.RunLogger` to the plain-Python layers: :func:`uavexp.experiment.train.train` or
:func:`uavexp.experiment.protocol.log`.
:func:`uavexp.cli.guard.guarded` turns what a job raises into the command's exit, ending the job's run through
the same :class:`JobRun`.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, cast

from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from uavexp import tracking
from uavexp.cli.compose import LAUNCHER_PLUGINS, to_yaml
from uavexp.config import ExperimentConfig, load_typed, to_typed

if TYPE_CHECKING:
    import pandas as pd

    from uavexp.tracking import Client


class UserError(ValueError):
    """A problem with the user's input: reported in one line, exit status 2 (a ValueError for API callers)."""


@dataclasses.dataclass(frozen=True)
class JobResult:
    """What a train or eval job left: its MLflow run, the store, its output directory, the evaluation summary.

    The episode records are in ``out_dir / "eval" / "episodes.csv"`` (also the run's artifact ``eval/episodes.csv``).
    """

    run_id: str
    tracking_uri: str
    out_dir: Path
    summary: pd.DataFrame
    experiment_id: str = ""


# ------------------------------------------------------------------------------------- Hydra context
@dataclasses.dataclass(frozen=True)
class Job:
    """What a job knows of its Hydra context, read once: where it writes, what its command line chose, and
    whether it is one job of a ``-m`` sweep (on which launcher, how many at once). The command line reads it
    from Hydra (:meth:`from_hydra`, inside ``hydra.main``); the Python API builds it from a composed config
    (:meth:`from_config`), without a Hydra context.

    Example:
        >>> job = Job(output_dir=Path("out"), overrides=("seed=1",), choices={"world": "urban5"})
        >>> job.parallel_jobs, job.sweep_parent, job.sweep_state
        (1, None, None)
    """

    output_dir: Path
    #: The task's overrides of the command line (``hydra.overrides.task``).
    overrides: tuple[str, ...] = ()
    #: The chosen option of each config group (``hydra.runtime.choices``, without Hydra's own).
    choices: dict[str, str] = dataclasses.field(default_factory=dict)
    multirun: bool = False
    #: The job's number in its sweep.
    num: int = 0
    sweep_dir: Path | None = None
    #: The sweep's launcher: its ``_target_`` and joblib's ``n_jobs`` (None: not set).
    launcher: str = ""
    n_jobs: int | None = None

    @classmethod
    def from_hydra(cls) -> Job:
        """The context of the Hydra job this process runs (``HydraConfig``)."""
        return cls._of(cast(DictConfig, HydraConfig.get()))

    @classmethod
    def _of(cls, hc: DictConfig) -> Job:
        multirun = hc.mode is not None and str(getattr(hc.mode, "name", hc.mode)) == "MULTIRUN"
        launcher = hc.get("launcher") or {}
        n_jobs = launcher.get("n_jobs") if multirun else None
        return cls(
            output_dir=Path(hc.runtime.output_dir),
            overrides=tuple(str(o) for o in hc.overrides.task),
            choices={str(k): str(v) for k, v in hc.runtime.choices.items() if not str(k).startswith("hydra")},
            multirun=multirun,
            num=int(hc.job.get("num") or 0),
            sweep_dir=Path(hc.sweep.dir).absolute() if multirun else None,
            launcher=str(launcher.get("_target_", "")) if multirun else "",
            n_jobs=None if n_jobs is None else int(n_jobs),
        )

    @classmethod
    def from_config(cls, full: DictConfig, out_dir: str | Path | None) -> tuple[Job, DictConfig]:
        """The API's job of a config composed with its ``hydra`` node, writing to ``out_dir`` (None: a fresh
        folder of ``hydra.run.dir``, ending in ``-api``); and the task config, without that node."""
        with read_write(full.hydra), open_dict(full.hydra):
            full.hydra.mode = RunMode.RUN
            if not any(o.lstrip("+~").startswith("hydra.job.name=") for o in full.hydra.overrides.hydra):
                full.hydra.job.name = API_JOB_NAME
        if out_dir is None:
            path = _fresh(Path(str(OmegaConf.select(full, "hydra.run.dir"))).absolute())
        else:
            path = Path(out_dir).absolute()
        path.mkdir(parents=True, exist_ok=True)
        with read_write(full.hydra.runtime), open_dict(full.hydra.runtime):
            full.hydra.runtime.output_dir = str(path)
        task = copy.deepcopy(full)
        with read_write(task), open_dict(task):
            del task["hydra"]
        return cls._of(full.hydra), task

    @property
    def parallel_jobs(self) -> int:
        """How many jobs of this sweep run at once on this machine (joblib's ``n_jobs``; 1 outside a sweep)."""
        if not self.multirun or self.n_jobs is None:
            return 1
        return os.cpu_count() or 1 if self.n_jobs < 0 else self.n_jobs

    @property
    def on_cluster(self) -> bool:
        """Whether this job runs under a launcher that reserves CPUs per job (Ray, submitit)."""
        return any(f"hydra_plugins.{dist.replace('-', '_')}." in self.launcher for dist in LAUNCHER_PLUGINS.values())

    @property
    def sweep_parent(self) -> str | None:
        """The id of this job's sweep parent run (a ``-m`` multirun's job), else None."""
        return os.environ.get(tracking.PARENT_ENV) if self.multirun else None

    @property
    def sweep_state(self) -> Path | None:
        """This job's sweep's :func:`sweep_state` (None outside a sweep)."""
        return sweep_state(self.sweep_dir) if self.sweep_dir is not None else None


def with_job_threads(cfg: ExperimentConfig, job: Job) -> ExperimentConfig:
    """Under the Ray or submitit launchers, torch threads follow ``resources`` unless ``train.torch_threads`` is set.

    (Locally and under joblib, :func:`uavexp.runtime.set_threads` divides this machine's cores among parallel
    jobs.)
    """
    if cfg.train.torch_threads is not None or not job.on_cluster:
        return cfg
    threads = cfg.resources.torch_threads or cfg.resources.cpus_per_job
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, torch_threads=threads))


def run_name(cfg: ExperimentConfig, job: Job, prefix: str | None = None) -> str:
    """``ppo-shaped-urban5-s0``: algorithm, reward, world and seed, from the chosen groups."""
    if cfg.tracking.run_name:
        return cfg.tracking.run_name
    choices = job.choices
    parts = [
        prefix or cfg.algo.name,
        choices.get("reward") or "reward",
        choices.get("world") or "world",
        f"s{cfg.seed}",
    ]
    return "-".join(str(p) for p in parts)


def job_key(overrides: list[str]) -> str:
    """What identifies a job within its sweep (tag ``uavexp.job_key``): its overrides, sorted, less ``resume=``.

    Example:
        >>> job_key(["seed=1", "resume=abc", "reward=shaped"])
        'reward=shaped seed=1'
    """
    return " ".join(sorted(o for o in overrides if not o.lstrip("+~").startswith("resume=")))


def spool_dir(out_dir: str | Path) -> Path:
    """Where a job's records wait while its tracking server is away (:mod:`uavexp.tracking.spool`)."""
    return Path(out_dir) / "tracking-spool"


def sweep_state(sweep_dir: str | Path) -> Path:
    """What a sweep's jobs leave for each other and for its driver, in any process (basic, joblib, Ray,
    submitit): ``.tracking/`` in the sweep's directory, with the note of a store's outage (one warning for all
    the jobs) and a file per job whose records the store did not receive."""
    return Path(sweep_dir).absolute() / ".tracking"


def job_connect(cfg: ExperimentConfig, job: Job, reads: bool = False) -> Client:
    """The job's store, and the rule for a tracking server that does not answer when the job starts.

    A sweep's job is in an outage (its driver opened the sweep's parent run on this store, so it answered
    before): it starts at once, its run's creation and all its records kept in its spool until the store
    answers. A job that must read the store to start (``reads``: ``resume=``, ``run=``) waits for it up to
    ``tracking.outage_limit_s`` instead. A single job fails at once on a URI that answers nothing (a wrong
    URI, not an outage).
    """
    if job.sweep_parent is None:
        return tracking.connect(cfg.tracking.uri)
    if reads:
        return tracking.connect(cfg.tracking.uri, wait_s=cfg.tracking.outage_limit_s)
    return tracking.connect(cfg.tracking.uri, away_ok=True)


@dataclasses.dataclass
class JobRun:
    """The run of one job invocation, once started: made empty by the entry point (the command line's
    ``_entry``, the API's ``_run``), given to the job (which opens the run into it) and to :func:`guarded`,
    which ends the run through it when the job fails.

    Example:
        >>> run = JobRun()
        >>> run.end("FAILED") is None  # the job failed before its run started: nothing to end
        True
    """

    logger: tracking.RunLogger | None = None

    def started(self, logger: tracking.RunLogger) -> tracking.RunLogger:
        """Hold ``logger``, the job's run just opened; returns it."""
        if self.logger is not None and not self.logger.ended:
            raise RuntimeError(f"this job's run {self.logger.run_id} is open; a job has one run")
        self.logger = logger
        return logger

    @property
    def open(self) -> tracking.RunLogger | None:
        """The job's run if it started and has not ended."""
        return self.logger if self.logger is not None and not self.logger.ended else None

    def end(self, status: str) -> str | None:
        """End the job's run with ``status`` (:meth:`~uavexp.tracking.RunLogger.end`); its id, or None if it had
        not started or has ended."""
        run = self.open
        return None if run is None else run.end(status)

    def abandon(self, status: str) -> str | None:
        """End the job's run without waiting for the store (:meth:`~uavexp.tracking.RunLogger.abandon`); its id,
        or None if it had not started or has ended."""
        run = self.open
        return None if run is None else run.abandon(status)


def start_job_run(
    client: Client, cfg: ExperimentConfig, dcfg: DictConfig, job: Job, kind: str, name: str, into: JobRun
) -> tracking.RunLogger:
    """Open the job's run into ``into`` (before its params, so that a failure to log them ends it): the Hydra
    context as tags, the config as params and ``config.yaml``."""
    parent = cfg.tracking.parent_run or job.sweep_parent
    tags = {
        "uavexp.overrides": " ".join(job.overrides),
        "uavexp.job_key": job_key(list(job.overrides)),
        "uavexp.output_dir": str(job.output_dir),
        **{f"uavexp.choice.{k}": v for k, v in job.choices.items()},
    }
    run = into.started(
        tracking.open_run(
            client,
            cfg.tracking.experiment,
            name,
            kind,
            tags=tags,
            parent=parent,
            description=cfg.tracking.description,
            spool_dir=spool_dir(job.output_dir),
            outage_limit_s=cfg.tracking.outage_limit_s,
            notes=job.sweep_state,
        )
    )
    run.log_params(tracking.flatten(dataclasses.asdict(cfg)))
    run.log_text(to_yaml(dcfg), "config.yaml")
    run.log_text("\n".join(job.overrides) + "\n", "overrides.txt")
    return run  # its run_id a placeholder while the store has not created it: its end gives the store's


#: The file a sweep's job leaves in :func:`sweep_state` when the store did not receive its records
#: (:mod:`uavexp.cli.guard`).
UNDELIVERED = "undelivered-{job}.json"


def _stored_config(client: Client, run_id: str, key: str) -> ExperimentConfig:
    """The ``config.yaml`` of run ``run_id``, checked; UserError naming ``key`` if the run has none."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            path = tracking.download(client, run_id, "config.yaml", tmp)
        except ValueError:
            raise UserError(f"invalid {key}={run_id!r}: no such run in {client.tracking_uri}") from None
        return load_typed(path)


def _previous_job_run(client: Client, cfg: ExperimentConfig, job: Job) -> tracking.RunRecord | None:
    """This job's latest run under sweep ``cfg.resume`` (same :func:`job_key`), its dead runs marked FAILED
    first; UserError if it is running in another process."""
    key = job_key(list(job.overrides))
    runs = [
        r
        for r in tracking.search_runs(client, cfg.tracking.experiment, f"tags.uavexp.sweep_parent = '{cfg.resume}'")
        if r.tags.get("uavexp.job_key") == key
    ]
    if not runs:
        return None
    tracking.mark_dead_runs_failed(client, runs[0].experiment_id)
    latest = max((tracking.get_run(client, r.run_id) for r in runs), key=lambda r: r.start_time)
    if latest.status == "RUNNING":
        raise UserError(
            f"invalid resume={cfg.resume!r}: job '{key}' is running in run {latest.run_id} ({running_in(latest)})"
        )
    return latest


def running_in(record: tracking.RunRecord) -> str:
    """Where run ``record`` runs, from its process tags: ``process PID on HOST``."""
    return f"process {record.tags.get('uavexp.pid', '?')} on {record.tags.get('uavexp.host', '?')}"


def _stored_summary(client: Client, run_id: str) -> pd.DataFrame:
    """The evaluation breakdown (``eval/breakdown.csv``) of finished run ``run_id``."""
    import pandas as pd

    with tempfile.TemporaryDirectory() as tmp:
        return pd.read_csv(tracking.download(client, run_id, "eval/breakdown.csv", tmp))


# -------------------------------------------------------------------------------------------- train
def run_train_job(dcfg: DictConfig, job: Job, into: JobRun) -> JobResult:
    """The job of ``uavexp-train``: train, evaluate and log in one MLflow run, opened into ``into``."""
    from uavexp.experiment.train import train

    cfg = with_job_threads(to_typed(dcfg), job)
    client = job_connect(cfg, job, reads=bool(cfg.resume))
    out_dir = job.output_dir
    if cfg.resume and cfg.resume == job.sweep_parent:  # -m ... resume=<the sweep's parent>: this job's own run
        previous = _previous_job_run(client, cfg, job)
        if previous is not None and previous.status == "FINISHED":
            print(f"uavexp-train: skipped, finished in run {previous.run_id} of sweep {cfg.resume}", file=sys.stderr)
            summary = _stored_summary(client, previous.run_id)
            return JobResult(previous.run_id, client.tracking_uri, out_dir, summary, previous.experiment_id)
        cfg = dataclasses.replace(cfg, resume=None if previous is None else previous.run_id)
    if cfg.resume:
        try:
            tracking.get_run(client, cfg.resume)
        except ValueError:
            raise UserError(f"invalid resume={cfg.resume!r}: no such run in {client.tracking_uri}") from None
        stored = _stored_config(client, cfg.resume, "resume")
        cfg = with_job_threads(
            dataclasses.replace(
                stored, tracking=dataclasses.replace(stored.tracking, uri=cfg.tracking.uri), resume=cfg.resume
            ),
            job,
        )
        assert cfg.resume is not None  # kept by the replace above
        run = into.started(
            tracking.resume_run(
                client,
                cfg.resume,
                {"uavexp.resumed_in": str(out_dir)},
                spool_dir=spool_dir(out_dir),
                outage_limit_s=cfg.tracking.outage_limit_s,
            )
        )
    else:
        run = start_job_run(client, cfg, dcfg, job, "train", run_name(cfg, job), into)
    _, summary = train(cfg, out_dir, client, run, resume=cfg.resume, parallel_jobs=job.parallel_jobs)
    run_id = run.end("FINISHED")
    return JobResult(run_id, client.tracking_uri, out_dir, summary, tracking.get_run(client, run_id).experiment_id)


# --------------------------------------------------------------------------------------------- eval
def _sim_groups_named(job: Job) -> set[str]:
    """The sim groups (``world``, ``energy``, ``reward``, ``selector``) that this job's command line sets, as a
    group (``world=grid_city``) or a key (``world.n_obstacles=10``): with ``run=``, they replace the run's."""
    from uavexp.sim.config import SIM_GROUPS

    named = {str(o).lstrip("+~").split("=", 1)[0].split(".", 1)[0] for o in job.overrides}
    return named & set(SIM_GROUPS)


def run_eval_job(dcfg: DictConfig, job: Job, into: JobRun) -> JobResult:
    """The job of ``uavexp-eval``: evaluate a model, a run or a baseline in an MLflow run, opened into ``into``.

    With two or more cores for the job (:func:`uavexp.runtime.threads_for`) and episodes enough
    (:func:`uavexp.experiment.protocol.worker_count`), a worker process (:class:`uavexp.runtime.Workers`, one
    per core) loads and checks the policy while this one imports MLflow; then the episodes and figures are
    spread over the workers. The run starts once the policy has
    loaded: a file that is no model leaves no run.
    """
    from uavexp.cli.eval_policy import EvalPolicy, eval_worker_modules, load_eval_policy
    from uavexp.experiment import protocol
    from uavexp.runtime import Workers, prestart, threads_for

    cfg = with_job_threads(to_typed(dcfg), job)
    out_dir = job.output_dir
    workers = protocol.worker_count(cfg, threads_for(cfg.train.torch_threads, job.parallel_jobs))  # on its cores
    preload = eval_worker_modules(cfg)
    if workers > 1:
        prestart(preload)  # the workers' imports, beside this process's
    tmp = tempfile.TemporaryDirectory()
    client = None
    model_path: str | None = cfg.model
    algo = cfg.algo.name
    if cfg.policy is None and cfg.model is None and cfg.run is not None:
        client = job_connect(cfg, job, reads=True)
        try:
            tracking.get_run(client, cfg.run)
            model_path = str(tracking.download(client, cfg.run, "model/model.zip", tmp.name))
        except ValueError:
            raise UserError(f"invalid run={cfg.run!r}: no run with a model in {client.tracking_uri}") from None
        stored = _stored_config(client, cfg.run, "run")
        cfg, algo = cfg.in_env_of(stored, keep=_sim_groups_named(job)), stored.algo.name
    # Each process runs torch on one thread when the job's cores are its processes.
    policy = EvalPolicy(cfg, model_path, algo, cfg.train.torch_threads if workers <= 1 else 1, job.parallel_jobs)
    # The workers load torch, SB3 and the policy; this process only imports MLflow and hands out the work.
    with Workers(workers, preload, here=False) as pool:
        if client is None and pool.n > 1:
            tracking.warm_up(cfg.tracking.uri)  # MLflow's imports while the forkserver imports; the store untouched
        loading = pool.submit(load_eval_policy, policy)  # returns once the forkserver has forked the worker
        if client is None and pool.n > 1 and cfg.policy is None and model_path is None:
            client = job_connect(cfg, job)  # the shipped policy: no input of the user's to refuse
        env_cfg, source = loading.result()
        if client is None:  # connected after a model file is checked, so a bad file leaves no trace in the store
            client = job_connect(env_cfg, job)
        name = env_cfg.tracking.run_name or f"eval-{source}-s{env_cfg.seed}"
        run = start_job_run(client, env_cfg, dcfg, job, "eval", name, into)
        if env_cfg.run:
            run.set_tags({"uavexp.evaluated_run": env_cfg.run})
        result = protocol.compute(policy, env_cfg, out_dir / "eval", pool)
    policy.forget()
    protocol.log(run, result)
    run_id = run.end("FINISHED")
    tmp.cleanup()
    return JobResult(
        run_id, client.tracking_uri, out_dir, result.summary, tracking.get_run(client, run_id).experiment_id
    )


# ------------------------------------------------------------------------------ the API's job context
#: Hydra's job name for API jobs: output directories end in ``-api`` (``-cli`` for the command line).
API_JOB_NAME = "api"


def _fresh(path: Path) -> Path:
    """``path``, or ``path-1``, ``path-2``, ... when it exists (two jobs within a second)."""
    out, i = path, 0
    while out.exists():
        i += 1
        out = path.with_name(f"{path.name}-{i}")
    return out
