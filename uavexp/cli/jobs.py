"""Command-line apps (the only module that touches Hydra): ``uavexp-train``, ``uavexp-eval``, ``uavexp-report``.

Before Hydra runs anything, every job of the command line (each combination
of a ``-m`` sweep) is composed and checked; a bad override, type or value
exits with status 2 and one line naming the key, and no run is created.

Examples:
    uavexp-train                                   # PPO, shaped reward, 5 obstacles; eval on 0/5/10 x 1000
    uavexp-train train.timesteps=50000 reward=paper world=urban10
    uavexp-train -m reward=paper,shaped seed=0,1,2 hydra/launcher=joblib
    uavexp-train +experiment=paper_table2
    uavexp-eval                            # the shipped policy on the paper's protocol
    uavexp-eval run=<mlflow run id>        uavexp-eval model=outputs/.../model.zip        uavexp-eval policy=random
    uavexp-report experiment=reward_ablation
"""

from __future__ import annotations

import dataclasses
import gc
import importlib.util
import itertools
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.utils import JobReturn
from hydra.errors import OverrideParseException
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf, read_write

from uavexp import tracking
from uavexp.config import LAUNCHER_PLUGINS, ExperimentConfig, load_typed, register_configs, to_typed

if TYPE_CHECKING:
    import pandas as pd

CONFIG_MODULE = "uavexp.conf"
_VALUE_FLAGS = {"--cfg", "-c", "--config-name", "-cn", "--config-path", "-cp", "--config-dir", "-cd", "--package", "-p"}
_NO_CHECK_FLAGS = {"--help", "-h", "--hydra-help", "--info", "-i", "--shell-completion", "-sc", "--version"}
_MAX_CHECKED_JOBS = 256

register_configs()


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


def one_line(exc: BaseException) -> str:
    parts = [str(exc)]
    if exc.__cause__ is not None and str(exc.__cause__) not in parts[0]:
        parts.append(str(exc.__cause__))
    text = " ".join(line.strip() for p in parts for line in p.splitlines() if line.strip())
    return text.replace("Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.", "").strip()


def die(prog: str, message: str, code: int = 2) -> None:
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(code)


def split_argv(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Hydra flags and overrides of a command line."""
    flags, overrides = [], []
    it = iter(argv)
    for arg in it:
        if arg.startswith("-"):
            flags.append(arg)
            if arg in _VALUE_FLAGS:
                flags.append(next(it, ""))
        else:
            overrides.append(arg)
    return flags, overrides


def expand_sweep(overrides: list[str]) -> list[list[str]]:
    """The jobs of a sweep: the cartesian product of its comma-separated overrides."""
    parsed = OverridesParser.create().parse_overrides(overrides)
    lists = []
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():  # interval(a,b): a sweeper's (e.g. Optuna's) to sample; checked at a
                start = o.value().start
                lists.append([f"{key}={int(start) if float(start).is_integer() else start}"])
                continue
            lists.append([f"{key}={v}" for v in o.sweep_string_iterator()])
        else:
            lists.append([f"{key}={o.get_value_element_as_str()}"])
    return [list(job) for job in itertools.islice(itertools.product(*lists), _MAX_CHECKED_JOBS)]


def _search_path(flags: list[str]) -> list[str]:
    """``--config-dir DIR`` as the override that puts DIR on the search path, as Hydra's own run does."""
    dirs = [v for f, v in itertools.pairwise(flags) if f in ("--config-dir", "-cd")]
    dirs += [f.split("=", 1)[1] for f in flags if f.startswith("--config-dir=")]
    if not dirs or not dirs[-1]:
        return []
    path = os.path.abspath(dirs[-1]).replace("\\", "\\\\").replace("'", "\\'")
    return [f"hydra.searchpath=['file://{path}']"]


def compose(config_name: str, overrides: list[str], return_hydra_config: bool = False) -> DictConfig:
    """Compose a config with Hydra's compose API (also for notebooks and tests)."""
    GlobalHydra.instance().clear()
    with hydra.initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3"):
        return hydra.compose(config_name=config_name, overrides=overrides, return_hydra_config=return_hydra_config)


def _check_launcher(prog: str, overrides: list[str]) -> None:
    """``hydra/launcher=ray`` (or ``submitit_*``) without its plugin: say which extra installs it."""
    for o in overrides:
        key, _, value = o.lstrip("+").partition("=")
        dist = LAUNCHER_PLUGINS.get(value) if key == "hydra/launcher" else None
        if dist is not None and importlib.util.find_spec(f"hydra_plugins.{dist.replace('-', '_')}") is None:
            die(prog, f"invalid {key}={value}: needs {dist}; install it with: pip install -e '.[distributed]'")


def check_command_line(prog: str, config_name: str, argv: Sequence[str]) -> None:
    """Compose and type-check every job of the command line; exit 2 with one line on the first error."""
    flags, overrides = split_argv(argv)
    if any(f in _NO_CHECK_FLAGS for f in flags):
        return
    multirun = "-m" in flags or "--multirun" in flags
    _check_launcher(prog, overrides)
    overrides = [o for o in overrides if not o.lstrip("+~").startswith("hydra")]
    try:
        jobs = expand_sweep(overrides) if multirun else [overrides]
        for job in jobs:
            tracking.check_uri(to_typed(compose(config_name, [*job, *_search_path(flags)])).tracking.uri)
    except Exception as e:  # composition, parse and validation errors of every kind
        message = one_line(e)
        if isinstance(e, OverrideParseException) and e.override not in message:  # Hydra names it only sometimes
            message = f"invalid override {e.override!r}: {message}"
        die(prog, message)
    finally:
        GlobalHydra.instance().clear()


def _multirun() -> bool:
    """Whether this Hydra job is one job of a ``-m`` sweep."""
    hc = HydraConfig.get()
    return hc.mode is not None and hc.mode.name == "MULTIRUN"


def _parallel_jobs() -> int:
    if not _multirun():
        return 1
    hc = HydraConfig.get()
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

    (Locally and under joblib, :func:`uavexp.train.set_threads` divides this machine's cores among parallel jobs.)
    """
    if cfg.train.torch_threads is not None or not _on_cluster():
        return cfg
    threads = cfg.resources.torch_threads or cfg.resources.cpus_per_job
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, torch_threads=threads))


def _job_config_yaml(dcfg: DictConfig) -> str:
    plain = OmegaConf.to_container(dcfg, resolve=True)
    assert isinstance(plain, dict)
    plain.pop("hydra", None)
    return OmegaConf.to_yaml(plain)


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


def _start_run(client: Any, cfg: ExperimentConfig, dcfg: DictConfig, kind: str, name: str) -> Any:
    import mlflow

    exp_id = tracking.experiment_id(client, cfg.tracking.experiment)
    for run_id in tracking.mark_dead_runs_failed(client, exp_id):
        print(
            f"note: run {run_id} was RUNNING but its process is gone; marked FAILED "
            f"(continue it with: uavexp-train resume={run_id})",
            file=sys.stderr,
        )
    hc = HydraConfig.get()
    parent = cfg.tracking.parent_run or (os.environ.get(tracking.PARENT_ENV) if _multirun() else None)
    tags = {
        **tracking.provenance_tags(),
        **tracking.process_tags(),
        "uavexp.kind": kind,
        "uavexp.study": cfg.tracking.experiment,
        "uavexp.overrides": " ".join(hc.overrides.task),
        "uavexp.output_dir": hc.runtime.output_dir,
        **{f"uavexp.choice.{k}": str(v) for k, v in hc.runtime.choices.items() if not k.startswith("hydra")},
    }
    if parent:
        tags["uavexp.sweep_parent"] = parent
    run = mlflow.start_run(experiment_id=exp_id, run_name=name, parent_run_id=parent, tags=tags)
    params = tracking.flatten(dataclasses.asdict(cfg))
    items = list(params.items())
    for i in range(0, len(items), 100):
        mlflow.log_params(dict(items[i : i + 100]))
    mlflow.log_text(_job_config_yaml(dcfg), "config.yaml")
    mlflow.log_text("\n".join(hc.overrides.task) + "\n", "overrides.txt")
    return run


def _end_active_run(status: str) -> str | None:
    """End MLflow's active run, if there is one, with ``status``; its id. MLflow is imported by the jobs that
    track (a job that fails before has none to end, and this leaves MLflow unimported)."""
    mlflow = sys.modules.get("mlflow")
    active = getattr(mlflow, "active_run", None)
    run = active() if active is not None else None
    if run is None:
        return None
    mlflow.end_run(status)  # type: ignore[union-attr]
    return str(run.info.run_id)


def _guarded(prog: str, body: Callable[[], Any]) -> Any:
    """Run ``body``: user errors in one line (exit 2), interruption marks the run KILLED (exit 130)."""
    try:
        return body()
    except (UserError, ValueError) as e:
        _end_active_run("FAILED")
        die(prog, one_line(e))
    except KeyboardInterrupt:
        run_id = _end_active_run("KILLED")
        if run_id is not None:
            print(
                f"{prog}: interrupted; run {run_id} marked KILLED, checkpoint kept; "
                f"continue with: uavexp-train resume={run_id}",
                file=sys.stderr,
            )
        sys.exit(130)
    except BaseException:
        _end_active_run("FAILED")
        raise
    return None


# ------------------------------------------------------------------------------------------ train
def run_train_job(dcfg: DictConfig) -> JobResult:
    """The job of ``uavexp-train`` (in a Hydra job context): train, evaluate and log in one MLflow run."""
    import mlflow

    from uavexp.train import train

    cfg = with_job_threads(to_typed(dcfg))
    client = tracking.connect(cfg.tracking.uri)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    if cfg.resume:
        try:
            old = client.get_run(cfg.resume)
        except Exception:
            raise UserError(f"invalid resume={cfg.resume!r}: no such run in {client.tracking_uri}") from None
        with tempfile.TemporaryDirectory() as tmp:
            path = mlflow.artifacts.download_artifacts(run_id=cfg.resume, artifact_path="config.yaml", dst_path=tmp)
            stored = load_typed(path)
        cfg = with_job_threads(
            dataclasses.replace(
                stored, tracking=dataclasses.replace(stored.tracking, uri=cfg.tracking.uri), resume=cfg.resume
            )
        )
        mlflow.start_run(run_id=old.info.run_id)
        mlflow.set_tags({**tracking.process_tags(), "uavexp.resumed_in": str(out_dir)})
        run_id = old.info.run_id
    else:
        _start_run(client, cfg, dcfg, "train", run_name(cfg))
        run_id = None
    _, summary = train(cfg, out_dir, run_id, _parallel_jobs())
    active = mlflow.active_run()
    mlflow.end_run("FINISHED")
    return JobResult(active.info.run_id, client.tracking_uri, out_dir, summary)


def _print_result(result: JobResult) -> float:
    from uavexp.evaluate import format_table

    print(format_table(result.summary))
    print(f"MLflow run {result.run_id} in {result.tracking_uri}")
    return float(result.summary["completion_rate"].mean())


def _train_job(dcfg: DictConfig) -> float:
    return _print_result(run_train_job(dcfg))


@hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name="config", version_base="1.3")
def _train_main(dcfg: DictConfig) -> float:
    return _guarded("uavexp-train", lambda: _train_job(dcfg))


def _freeze_for_exit() -> None:
    """At a command's end: the objects made so far are left out of the cyclic garbage collection that
    Python runs at exit (over everything torch, MLflow and Hydra made: 0.7 s of a 13 s evaluation);
    atexit handlers and file closing run as before."""
    gc.freeze()


def train_main() -> None:
    check_command_line("uavexp-train", "config", sys.argv[1:])
    _train_main()
    _freeze_for_exit()


# ------------------------------------------------------------------------------------------- eval
def run_eval_job(dcfg: DictConfig) -> JobResult:
    """The job of ``uavexp-eval`` (in a Hydra job context): evaluate a model, a run or a baseline in an MLflow run."""
    import mlflow

    from uavexp.agents import ClimbCruisePolicy, RandomPolicy
    from uavexp.agents.learned import load_model
    from uavexp.agents.oracle import OraclePolicy
    from uavexp.envs.sb3 import UAVNavVecEnv
    from uavexp.train import evaluate_and_log, set_threads

    cfg = with_job_threads(to_typed(dcfg))
    set_threads(cfg, _parallel_jobs())  # torch's default, all cores per job, oversubscribes a sweep
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    tmp = tempfile.TemporaryDirectory()
    source: str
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
            client.get_run(cfg.run)
            model_path = mlflow.artifacts.download_artifacts(
                run_id=cfg.run, artifact_path="model/model.zip", dst_path=tmp.name
            )
            conf_path = mlflow.artifacts.download_artifacts(
                run_id=cfg.run, artifact_path="config.yaml", dst_path=tmp.name
            )
        except Exception:
            raise UserError(f"invalid run={cfg.run!r}: no run with a model in {client.tracking_uri}") from None
        stored = load_typed(conf_path)
        cfg = cfg.in_env_of(stored)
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
    _start_run(client, cfg, dcfg, "eval", cfg.tracking.run_name or f"eval-{source}-s{cfg.seed}")
    if cfg.run:
        mlflow.set_tag("uavexp.evaluated_run", cfg.run)
    summary = evaluate_and_log(policy, cfg, out_dir / "eval")
    active = mlflow.active_run()
    mlflow.end_run("FINISHED")
    tmp.cleanup()
    return JobResult(active.info.run_id, client.tracking_uri, out_dir, summary)


def _eval_job(dcfg: DictConfig) -> float:
    return _print_result(run_eval_job(dcfg))


@hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name="config", version_base="1.3")
def _eval_main(dcfg: DictConfig) -> float:
    return _guarded("uavexp-eval", lambda: _eval_job(dcfg))


def eval_main() -> None:
    check_command_line("uavexp-eval", "config", sys.argv[1:])
    _eval_main()
    _freeze_for_exit()


# ----------------------------------------------------------------------------------------- report
def report_main(argv: Sequence[str] | None = None) -> None:
    from uavexp.report import main

    sys.exit(main(sys.argv[1:] if argv is None else list(argv)))


# ------------------------------------------------------------------------------------------ sweep
class SweepCallback(Callback):
    """A multirun gets one parent MLflow run; its jobs find it in their environment, wherever they run.

    The parent's id travels in each job's config as ``hydra.job.env_set``, which Hydra applies in the job's
    own process: on this machine (basic, joblib), a Ray worker or a SLURM node alike.
    """

    def __init__(self) -> None:
        self.parent: str | None = None
        self.client: Any = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        cfg = to_typed(config)
        self.client = tracking.connect(cfg.tracking.uri)
        exp_id = tracking.experiment_id(self.client, cfg.tracking.experiment)
        overrides = " ".join(config.hydra.overrides.task)
        run = self.client.create_run(
            exp_id,
            run_name=f"sweep-{Path(str(config.hydra.sweep.dir)).name}",
            tags={
                **tracking.provenance_tags(),
                **tracking.process_tags(),  # a sweep whose process dies is marked FAILED by the next start here
                "uavexp.kind": "sweep",
                "uavexp.study": cfg.tracking.experiment,
                "uavexp.overrides": overrides,
                "uavexp.sweep_dir": str(config.hydra.sweep.dir),
            },
        )
        self.parent = run.info.run_id
        # Every job's config is composed from these overrides (Hydra's load_sweep_config).
        with read_write(config.hydra.overrides):
            config.hydra.overrides.hydra.append(f"++hydra.job.env_set.{tracking.PARENT_ENV}={self.parent}")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self.parent is not None:
            self.client.set_terminated(self.parent, "FINISHED")

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        pass
