"""The typed experiment config: one dataclass per config group and :class:`ExperimentConfig` over them.

The groups ``world``, ``energy``, ``reward`` and ``selector`` use the
simulation's own dataclasses (:mod:`uavexp.sim.config`); this module adds
``algo``, ``train``, ``eval``, ``tracking``, ``render`` and ``resources``.
:data:`GROUPS` lists the groups once. The CLI (:mod:`uavexp.cli`) registers
these schemas with Hydra, so composition checks keys and types; :func:`to_typed`
then builds the dataclasses, whose ``__post_init__`` checks every value for
meaning, so a bad value fails before anything runs. :meth:`ExperimentConfig.sim`
is the one translation to the simulation's config. This module uses OmegaConf
(for the composed node and stored ``config.yaml`` files), not Hydra.

Example:
    >>> from omegaconf import OmegaConf
    >>> cfg = to_typed(OmegaConf.structured(ExperimentConfig))
    >>> cfg.eval.obstacles, cfg.algo.name
    ([0, 5, 10], 'ppo')
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from uavexp.agents import registry
from uavexp.sim import presets
from uavexp.sim.config import (
    GROUP_TYPES,
    MAX_GROUND_FILL,
    SENSOR_FIELDS,
    SIM_GROUPS,
    EnergyConfig,
    RewardConfig,
    SelectorConfig,
    SimConfig,
    WorldConfig,
    invalid,
)
from uavexp.sim.fields import Spec, check_fields, choice, flag, integer, number


def _int_at_least(name: str, value: Any, low: int) -> None:
    """The check of an ``integer(..., ge=low)`` field, for the values of lists and of ``algo.kwargs``."""
    Spec("integer", low=low).check(name, value)


@dataclass
class AlgoConfig:
    """An SB3 algorithm: ``name`` and keyword arguments for its constructor (SB3 defaults when empty)."""

    name: str = "ppo"
    policy: str = "MlpPolicy"
    kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        entry = registry.spec(self.name)
        if self.policy not in entry.policies:
            invalid("algo.policy", self.policy, f"valid values are {', '.join(entry.policies)}")
        valid = registry.tunable_arguments(self.name)
        for key in self.kwargs:
            if key not in valid:
                invalid(
                    f"algo.kwargs.{key}",
                    self.kwargs[key],
                    f"not a {self.name.upper()} argument; valid: {', '.join(valid)}",
                )
        for key in ("learning_rate", "gamma", "gae_lambda", "clip_range", "ent_coef", "vf_coef", "max_grad_norm"):
            v = self.kwargs.get(key)
            if v is not None and (
                isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or not math.isfinite(v)
            ):
                invalid(f"algo.kwargs.{key}", v, "must be a finite number >= 0")
        for key in ("n_steps", "batch_size", "n_epochs", "buffer_size"):
            v = self.kwargs.get(key)
            if v is not None:
                _int_at_least(f"algo.kwargs.{key}", v, 1)
        g = self.kwargs.get("gamma")
        if g is not None and g > 1:
            invalid("algo.kwargs.gamma", g, "must be in [0, 1]")


#: The teachers of ``train.warm_start``, and the algorithms whose policy it trains (an actor and a critic over
#: single observations; DQN's Q-network and RecurrentPPO's states are not that).
WARM_STARTS = ("none", "heuristic")
WARM_START_ALGOS = ("ppo", "a2c", "maskable_ppo")


@dataclass
class TrainConfig:
    """Training budget, environments, periodic evaluation and checkpoints."""

    timesteps: int = integer(300_000, ge=1)
    n_envs: int = integer(16, ge=1)
    #: Obstacle counts of the training worlds, dealt round-robin over the n_envs worlds (None: world.n_obstacles).
    obstacles: list[int] | None = None
    #: A mixture of world families to train on, world preset -> weight: the n_envs worlds dealt among them by
    #: weight, each sensed as ``world`` senses (:mod:`uavexp.envs.mixture`). Empty: ``world`` alone.
    worlds: dict[str, float] = field(default_factory=dict)
    #: One family of ``worlds`` left out of the training batch (a leave-one-family-out run: trained on the
    #: others, tested on this one); None: none.
    leave_out: str | None = None
    #: Env steps between periodic evaluations (0: none).
    eval_freq: int = integer(50_000, ge=0)
    eval_episodes: int = integer(200, ge=1)
    #: Env steps between checkpoints (0: only the final one).
    checkpoint_freq: int = integer(50_000, ge=0)
    #: None: the cores divided among the jobs that run in parallel.
    torch_threads: int | None = integer(None, ge=1, optional=True)
    progress_bar: bool = flag(True)
    #: Without a progress bar (disabled, or no terminal): env steps between the one-line reports (0: none).
    log_every: int = integer(50_000, ge=0)
    #: A warm start before the algorithm trains: ``heuristic``, the policy first learns the climb-and-cruise
    #: heuristic's actions (and its critic their returns) on the training worlds
    #: (:mod:`uavexp.agents.imitation`); ``none``: none. PPO, A2C and MaskablePPO.
    warm_start: str = choice("none", WARM_STARTS)
    #: Env steps the teacher flies for the warm start; they count in ``timesteps`` (the algorithm trains fewer).
    warm_start_steps: int = integer(65_536, ge=1)
    #: Passes of the warm start's updates over its steps.
    warm_start_epochs: int = integer(30, ge=1)
    #: After a warm start, env steps of the algorithm's training whose updates train the critic only (the
    #: actor keeps the teacher's behaviour while the critic learns the algorithm's value targets).
    warm_start_critic_steps: int = integer(0, ge=0)
    #: After a warm start, env steps of the algorithm's training after whose updates the actor takes
    #: imitation updates too, fewer as training goes on (:class:`uavexp.agents.imitation.KeepImitating`); 0: none.
    warm_start_keep_steps: int = integer(0, ge=0)

    def __post_init__(self) -> None:
        check_fields(self, "train")
        if self.warm_start != "none" and self.warm_start_steps >= self.timesteps:
            invalid(
                "train.warm_start_steps",
                self.warm_start_steps,
                f"must be below train.timesteps ({self.timesteps}): the warm start's steps count in the budget",
            )
        if self.obstacles is not None:
            if not self.obstacles:
                invalid("train.obstacles", self.obstacles, "list at least one obstacle count, or null")
            for n in self.obstacles:
                _int_at_least("train.obstacles", n, 0)
        if self.worlds:
            _check_mixture(self)
        if self.leave_out is not None and (not isinstance(self.leave_out, str) or self.leave_out not in self.worlds):
            valid = ", ".join(self.worlds) if self.worlds else "none: train.worlds is empty"
            invalid("train.leave_out", self.leave_out, f"must be a family of train.worlds or null; families: {valid}")
        if self.leave_out is not None and len(self.worlds) < 2:
            invalid("train.leave_out", self.leave_out, "leaves no family to train on: train.worlds has one")

    @property
    def families(self) -> dict[str, float]:
        """The families the batch trains on: ``worlds`` less ``leave_out``.

        >>> TrainConfig(worlds={"urban5": 1.0, "windy": 2.0}, leave_out="urban5").families
        {'windy': 2.0}
        """
        return {name: w for name, w in self.worlds.items() if name != self.leave_out}


def _check_mixture(train: TrainConfig) -> None:
    worlds = train.worlds
    valid = presets.names("world")
    for name, weight in worlds.items():
        if name not in valid:
            invalid(f"train.worlds.{name}", weight, f"not a world preset; valid: {', '.join(valid)}")
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0 < weight < math.inf:
            invalid(f"train.worlds.{name}", weight, "a weight must be a finite number > 0")
    if train.obstacles is not None:
        invalid("train.obstacles", train.obstacles, "must be null with train.worlds (each family has its own)")
    if train.n_envs < len(worlds):
        invalid("train.n_envs", train.n_envs, f"must be at least the {len(worlds)} families of train.worlds")


@dataclass
class EvalConfig:
    """The evaluation protocol (Sec. IV): ``episodes`` random worlds for each obstacle count."""

    obstacles: list[int] = field(default_factory=lambda: [0, 5, 10])
    episodes: int = integer(1000, ge=1)
    #: Episode k of every obstacle count is seeded ``seed + k``; training seeds stay below it.
    seed: int = integer(1_000_000, ge=0)
    deterministic: bool = flag(True)
    #: Worlds evaluated together in one batch.
    batch_size: int = integer(500, ge=1)
    #: Episodes drawn as trajectory figures (Fig. 5).
    trajectories: int = integer(4, ge=0)
    #: Also plan every episode with the oracle and report SPL (about 20 ms per episode).
    spl: bool = flag(False)

    def __post_init__(self) -> None:
        check_fields(self, "eval")
        if not self.obstacles:
            invalid("eval.obstacles", self.obstacles, "must list at least one obstacle count")
        for n in self.obstacles:
            _int_at_least("eval.obstacles", n, 0)


@dataclass
class TrackingConfig:
    """Where runs go: ``uri`` None means ``sqlite:///<project root>/outputs/mlflow.db``."""

    uri: str | None = None
    #: MLflow experiment (one per study).
    experiment: str = "uavexp"
    run_name: str | None = None
    log_model: bool = flag(True)
    #: Log the run as a child of this MLflow run (``uavexp-tune`` sets it; a ``-m`` sweep's jobs find theirs alone).
    parent_run: str | None = None
    #: The experiment's description in the MLflow UI (markdown), set when a run creates the experiment.
    description: str | None = None
    #: Seconds the end of a job waits for a tracking server that does not answer (its records kept on disk).
    outage_limit_s: float = number(300.0, gt=0, unit="s")

    def __post_init__(self) -> None:
        check_fields(self, "tracking")
        if self.uri is not None:
            schemes = ("sqlite:///", "http://", "https://", "file:", "postgresql", "mysql", "databricks")
            if not isinstance(self.uri, str) or not self.uri.startswith(schemes):
                invalid(
                    "tracking.uri",
                    self.uri,
                    f"expected an MLflow tracking URI starting with one of {', '.join(schemes)}",
                )
        if not isinstance(self.experiment, str) or not self.experiment.strip():
            invalid("tracking.experiment", self.experiment, "must be a non-empty name")
        if self.description is not None and not isinstance(self.description, str):
            invalid("tracking.description", self.description, "expected a text (markdown) or null")


@dataclass
class RenderConfig:
    """Episode replays of the evaluation (:mod:`uavexp.report.replays`): a GIF and a 3D PNG each, under ``replays/``."""

    #: Episodes per obstacle count (0: none); the first success and each failure cause that occurred are included.
    episodes: int = integer(2, ge=0)

    def __post_init__(self) -> None:
        check_fields(self, "render")


@dataclass
class ResourcesConfig:
    """What one job of a sweep asks a cluster for: the Ray and submitit launchers in ``conf/hydra/launcher`` read it.

    Local runs and joblib sweeps ignore it (they divide this machine's cores among the parallel jobs).
    """

    #: CPUs reserved per job (Ray ``num_cpus``, SLURM ``cpus_per_task``).
    cpus_per_job: int = integer(1, ge=1)
    #: Torch threads of a job under the Ray or submitit launchers (null: ``cpus_per_job``).
    #: ``train.torch_threads``, when set, wins.
    torch_threads: int | None = integer(None, ge=1, optional=True)
    #: Memory per job in GB (SLURM and submitit ``mem_gb``; Ray schedules by CPUs only here).
    mem_gb: int = integer(4, ge=1)
    #: Wall-clock limit per job in minutes (SLURM ``timeout_min``, submitit's local executor too).
    timeout_min: int = integer(120, ge=1)

    def __post_init__(self) -> None:
        check_fields(self, "resources")


@dataclass
class ExperimentConfig:
    """The whole experiment, as composed from ``conf/``."""

    seed: int = integer(0, ge=0)
    world: WorldConfig = field(default_factory=WorldConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    #: No terms by default, so that a ``reward`` group file sets its terms rather than merging into eq. 10's.
    reward: RewardConfig = field(default_factory=lambda: RewardConfig(terms={}))
    selector: SelectorConfig = field(default_factory=SelectorConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    resources: ResourcesConfig = field(default_factory=ResourcesConfig)
    #: uavexp-eval: a model zip, an MLflow run id, or a baseline policy (random, heuristic, oracle).
    model: str | None = None
    run: str | None = None
    policy: str | None = None
    #: uavexp-train: continue this MLflow run from its last checkpoint.
    resume: str | None = None

    def __post_init__(self) -> None:
        check_fields(self, "")
        if self.seed * 10_000 + self.train.n_envs >= self.eval.seed:
            invalid(
                "seed", self.seed, f"training seeds (seed*10000 + env index) must stay below eval.seed={self.eval.seed}"
            )
        fit = int(MAX_GROUND_FILL * self.world.size_m**2 / self.world.obstacle_size_min_m**2)
        for key, counts in (("eval.obstacles", self.eval.obstacles), ("train.obstacles", self.train.obstacles or [])):
            for n in counts:
                if n > fit:
                    invalid(key, n, f"more obstacles than fit in this world (at most {fit})")
        if self.policy is not None and self.policy not in BASELINES:
            invalid("policy", self.policy, f"valid values are {', '.join(BASELINES)}")
        if self.train.warm_start != "none" and self.algo.name not in WARM_START_ALGOS:
            invalid(
                "train.warm_start",
                self.train.warm_start,
                f"trains a feed-forward actor-critic policy, of algo {', '.join(WARM_START_ALGOS)}; "
                f"algo {self.algo.name!r} has none (train.warm_start=none for it)",
            )
        given = [k for k in ("model", "run", "policy") if getattr(self, k) is not None]
        if len(given) > 1:
            invalid(given[1], getattr(self, given[1]), f"give only one of model, run, policy (got {', '.join(given)})")

    def sim(self) -> SimConfig:
        """The simulation config of this experiment: its ``world``, ``energy``, ``reward`` and ``selector`` groups.

        The one translation from the experiment to the simulation; training, evaluation, the shipped policies,
        bench, tune and the API all build their envs from it.
        """
        return SimConfig(**{name: getattr(self, name) for name in SIM_GROUPS})

    def in_env_of(self, trained: ExperimentConfig, keep: Collection[str] = ()) -> ExperimentConfig:
        """This experiment's protocol (seed, ``eval``, ``tracking``, ...) in the env and algorithm that a model
        was trained with (``trained``: its run's config): how a stored model is evaluated. The sim groups in
        ``keep`` stay this experiment's: a model tested zero-shot in another world (``run=ID world=NAME``),
        sensed as it was trained to sense (the world's :data:`~uavexp.sim.config.SENSOR_FIELDS`, its
        observation among them, stay the trained run's: they are the model's inputs)."""
        taken = [name for name in (*SIM_GROUPS, "algo") if name == "algo" or name not in keep]
        out = dataclasses.replace(self, **{name: getattr(trained, name) for name in taken})
        if "world" in keep:
            sensed = {f: getattr(trained.world, f) for f in SENSOR_FIELDS}
            out = dataclasses.replace(out, world=dataclasses.replace(self.world, **sensed))
        return out


BASELINES = ("random", "heuristic", "oracle")
#: The config groups (``conf/<group>/``) and their schemas.
GROUPS: dict[str, type] = {
    **GROUP_TYPES,
    "algo": AlgoConfig,
    "train": TrainConfig,
    "eval": EvalConfig,
    "tracking": TrackingConfig,
    "render": RenderConfig,
    "resources": ResourcesConfig,
}


def schema(obj: Any) -> DictConfig:
    """A structured node of a dataclass (or instance), writable although the sim's dataclasses are frozen."""
    node = OmegaConf.structured(obj)

    def unfreeze(n: Any) -> None:
        n._set_flag("readonly", None)
        if isinstance(n, DictConfig):
            for key in n:
                child = n._get_node(key)
                if child is not None:
                    unfreeze(child)

    unfreeze(node)
    return node


def to_typed(cfg: DictConfig) -> ExperimentConfig:
    """Build the dataclasses (checking every value); ValueError names the bad key."""
    plain: dict[str, Any] = {}
    for key in cfg:
        if key == "hydra":  # Hydra's own node; parts of it are unresolvable outside a job
            continue
        node = cfg._get_node(key)
        assert node is not None  # key is one of cfg's own
        plain[str(key)] = (
            OmegaConf.to_container(node, resolve=True, throw_on_missing=True)
            if OmegaConf.is_config(node) and not isinstance(node._value(), (int, float, str, bool, type(None)))
            else cfg[key]
        )
    try:
        built = {name: cls(**plain.pop(name, {})) for name, cls in GROUPS.items()}
        return ExperimentConfig(**plain, **built)
    except TypeError as e:  # an unknown key in an unstructured config
        raise ValueError(f"invalid config: {e}") from None


def load_typed(path: str | Path) -> ExperimentConfig:
    """A run's stored ``config.yaml`` as a checked :class:`ExperimentConfig`."""
    merged = OmegaConf.merge(schema(ExperimentConfig), OmegaConf.load(path))
    assert isinstance(merged, DictConfig)  # a merge onto a DictConfig is one
    return to_typed(merged)
