"""The jobs of ``uavexp-train`` and ``uavexp-eval`` in a Hydra job context, and that context for the Python API.

A job reads its Hydra context (output directory, chosen groups, overrides, whether it is one job of a sweep
and how many run beside it), starts its tagged run (:func:`uavexp.tracking.start_run`), and hands the typed
config to the plain-Python layers: :func:`uavexp.train.train` or :func:`uavexp.protocol.evaluate_and_log`.
:func:`guarded` turns what a job raises into the command's exit: user errors in one line (status 2),
interruption as the run KILLED with its checkpoint kept (status 130).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from uavexp import tracking
from uavexp.cli.compose import LAUNCHER_PLUGINS, die, one_line, to_yaml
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
def _multirun() -> bool:
    """Whether this Hydra job is one job of a ``-m`` sweep."""
    hc = HydraConfig.get()
    return hc.mode is not None and hc.mode.name == "MULTIRUN"


def parallel_jobs() -> int:
    """How many jobs of this sweep run at once on this machine (joblib's ``n_jobs``; 1 outside a sweep)."""
    if not _multirun():
        return 1
    hc = cast(DictConfig, HydraConfig.get())  # Hydra types it HydraConf; it is the DictConfig of the hydra node
    n = hc.launcher.get("n_jobs") if "launcher" in hc else None
    if n is None:
        return 1
    return os.cpu_count() or 1 if int(n) < 0 else int(n)


def _on_cluster() -> bool:
    """Whether this job runs under a launcher that reserves CPUs per job (Ray, submitit)."""
    target = str(HydraConfig.get().launcher.get("_target_", "")) if _multirun() else ""
    return any(f"hydra_plugins.{dist.replace('-', '_')}." in target for dist in LAUNCHER_PLUGINS.values())


def with_job_threads(cfg: ExperimentConfig) -> ExperimentConfig:
    """Under the Ray or submitit launchers, torch threads follow ``resources`` unless ``train.torch_threads`` is set.

    (Locally and under joblib, :func:`uavexp.runtime.set_threads` divides this machine's cores among parallel
    jobs.)
    """
    if cfg.train.torch_threads is not None or not _on_cluster():
        return cfg
    threads = cfg.resources.torch_threads or cfg.resources.cpus_per_job
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, torch_threads=threads))


def run_name(cfg: ExperimentConfig, prefix: str | None = None) -> str:
    """``ppo-shaped-urban5-s0``: algorithm, reward, world and seed, from the chosen groups."""
    if cfg.tracking.run_name:
        return cfg.tracking.run_name
    choices = HydraConfig.get().runtime.choices if HydraConfig.initialized() else {}
    parts = [
        prefix or cfg.algo.name,
        choices.get("reward") or "reward",
        choices.get("world") or "world",
        f"s{cfg.seed}",
    ]
    return "-".join(str(p) for p in parts)


def start_job_run(client: Client, cfg: ExperimentConfig, dcfg: DictConfig, kind: str, name: str) -> str:
    """The job's run, active: the Hydra context as tags, the config as params and ``config.yaml``."""
    hc = HydraConfig.get()
    parent = cfg.tracking.parent_run or (os.environ.get(tracking.PARENT_ENV) if _multirun() else None)
    tags = {
        "uavexp.overrides": " ".join(hc.overrides.task),
        "uavexp.output_dir": hc.runtime.output_dir,
        **{f"uavexp.choice.{k}": str(v) for k, v in hc.runtime.choices.items() if not k.startswith("hydra")},
    }
    run = tracking.start_run(
        client,
        cfg.tracking.experiment,
        name,
        kind,
        tags=tags,
        params=tracking.flatten(dataclasses.asdict(cfg)),
        texts={"config.yaml": to_yaml(dcfg), "overrides.txt": "\n".join(hc.overrides.task) + "\n"},
        parent=parent,
        activate=True,
        description=cfg.tracking.description,
    )
    return run.run_id


def guarded(prog: str, body: Callable[[], Any]) -> Any:
    """Run ``body``: user errors in one line (exit 2), interruption marks the run KILLED (exit 130)."""
    try:
        return body()
    except (UserError, ValueError) as e:
        tracking.end_run("FAILED")
        die(prog, one_line(e))
    except KeyboardInterrupt:
        run_id = tracking.end_run("KILLED")
        if run_id is not None:
            print(
                f"{prog}: interrupted; run {run_id} marked KILLED, checkpoint kept; "
                f"continue with: uavexp-train resume={run_id}",
                file=sys.stderr,
            )
        sys.exit(130)
    except BaseException:
        tracking.end_run("FAILED")
        raise


def _stored_config(client: Client, run_id: str, key: str) -> ExperimentConfig:
    """The ``config.yaml`` of run ``run_id``, checked; UserError naming ``key`` if the run has none."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            path = tracking.download(client, run_id, "config.yaml", tmp)
        except ValueError:
            raise UserError(f"invalid {key}={run_id!r}: no such run in {client.tracking_uri}") from None
        return load_typed(path)


# -------------------------------------------------------------------------------------------- train
def run_train_job(dcfg: DictConfig) -> JobResult:
    """The job of ``uavexp-train`` (in a Hydra job context): train, evaluate and log in one MLflow run."""
    from uavexp.train import train

    cfg = with_job_threads(to_typed(dcfg))
    client = tracking.connect(cfg.tracking.uri)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.resume:
        try:
            tracking.get_run(client, cfg.resume)
        except ValueError:
            raise UserError(f"invalid resume={cfg.resume!r}: no such run in {client.tracking_uri}") from None
        stored = _stored_config(client, cfg.resume, "resume")
        cfg = with_job_threads(
            dataclasses.replace(
                stored, tracking=dataclasses.replace(stored.tracking, uri=cfg.tracking.uri), resume=cfg.resume
            )
        )
        assert cfg.resume is not None  # kept by the replace above
        run_id = tracking.resume_run(client, cfg.resume, {"uavexp.resumed_in": str(out_dir)}).run_id
    else:
        run_id = start_job_run(client, cfg, dcfg, "train", run_name(cfg))
    _, summary = train(cfg, out_dir, client, resume=cfg.resume, parallel_jobs=parallel_jobs())
    tracking.end_run("FINISHED")
    return JobResult(run_id, client.tracking_uri, out_dir, summary, tracking.get_run(client, run_id).experiment_id)


# --------------------------------------------------------------------------------------------- eval
def run_eval_job(dcfg: DictConfig) -> JobResult:
    """The job of ``uavexp-eval`` (in a Hydra job context): evaluate a model, a run or a baseline in an MLflow run."""
    from uavexp.agents import ClimbCruisePolicy, RandomPolicy
    from uavexp.agents.learned import load_model
    from uavexp.agents.oracle import OraclePolicy
    from uavexp.envs.sb3 import UAVNavVecEnv
    from uavexp.protocol import evaluate_and_log
    from uavexp.runtime import set_threads

    cfg = with_job_threads(to_typed(dcfg))
    set_threads(cfg.train.torch_threads, parallel_jobs())
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    tmp = tempfile.TemporaryDirectory()
    source: str
    policy: Any
    client = None  # connected after a model file is checked, so a bad file leaves no trace in the store
    if cfg.policy == "random":
        policy, source = RandomPolicy(cfg.seed), "random"
    elif cfg.policy == "heuristic":
        policy, source = ClimbCruisePolicy(cfg.sim()), "heuristic"
    elif cfg.policy == "oracle":
        policy, source = OraclePolicy(), "oracle"
    elif cfg.model is not None:
        space = UAVNavVecEnv(1, config=cfg.sim()).observation_space  # what the model must fit
        policy = load_model(cfg.model, algo=cfg.algo.name, observation_space=space, inference=True)
        source = Path(cfg.model).stem
    elif cfg.run is not None:
        client = tracking.connect(cfg.tracking.uri)
        try:
            tracking.get_run(client, cfg.run)
            model_path = tracking.download(client, cfg.run, "model/model.zip", tmp.name)
        except ValueError:
            raise UserError(f"invalid run={cfg.run!r}: no run with a model in {client.tracking_uri}") from None
        stored = _stored_config(client, cfg.run, "run")
        cfg = cfg.in_env_of(stored)
        assert cfg.run is not None  # in_env_of keeps it
        space = UAVNavVecEnv(1, config=cfg.sim()).observation_space
        policy = load_model(model_path, algo=stored.algo.name, observation_space=space, inference=True)
        source = f"run-{cfg.run[:8]}"
    else:
        # Nothing named: the policy shipped in the package, in the env it was trained for.
        from uavexp.policies import load_policy

        shipped = load_policy()
        cfg = cfg.in_env_of(shipped.config)
        policy, source = shipped.model, "shipped"
    if client is None:
        client = tracking.connect(cfg.tracking.uri)
    run_id = start_job_run(client, cfg, dcfg, "eval", cfg.tracking.run_name or f"eval-{source}-s{cfg.seed}")
    if cfg.run:
        tracking.set_tags({"uavexp.evaluated_run": cfg.run})
    summary = evaluate_and_log(policy, cfg, out_dir / "eval")
    tracking.end_run("FINISHED")
    tmp.cleanup()
    return JobResult(run_id, client.tracking_uri, out_dir, summary, tracking.get_run(client, run_id).experiment_id)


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


@contextmanager
def job_context(full: DictConfig, out_dir: str | Path | None) -> Iterator[DictConfig]:
    """Hydra's job context (``HydraConfig``, output directory) for a config composed with its ``hydra`` node, as
    ``hydra.main`` sets it; yields the task config (without the ``hydra`` node)."""
    with read_write(full.hydra), open_dict(full.hydra):
        full.hydra.mode = RunMode.RUN
        if not any(o.lstrip("+~").startswith("hydra.job.name=") for o in full.hydra.overrides.hydra):
            full.hydra.job.name = API_JOB_NAME
    hc = HydraConfig.instance()
    previous = hc.cfg
    try:
        hc.set_config(full)  # resolves ${hydra.job.name} and friends in hydra.run.dir
        if out_dir is None:
            path = _fresh(Path(str(OmegaConf.select(full, "hydra.run.dir"))).absolute())
        else:
            path = Path(out_dir).absolute()
        path.mkdir(parents=True, exist_ok=True)
        with read_write(full.hydra.runtime), open_dict(full.hydra.runtime):
            full.hydra.runtime.output_dir = str(path)
        hc.set_config(full)
        task = copy.deepcopy(full)
        with read_write(task), open_dict(task):
            del task["hydra"]
        yield task
    finally:
        hc.cfg = previous
