"""The policy that ``uavexp-eval`` evaluates, as its worker processes receive it.

:func:`eval_policy` resolves what the command names (a baseline, a model file,
or the shipped policy) and the env it runs in; :class:`EvalPolicy` is that
choice as a picklable description (:class:`uavexp.agents.portable.PolicyRef`),
which each process of the job loads once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from uavexp.agents.portable import PolicyRef
from uavexp.config import BASELINES, ExperimentConfig
from uavexp.experiment import WORKER_MODULES

#: What the forkserver of ``uavexp-eval``'s workers imports (:func:`uavexp.runtime.prestart`).
EVAL_WORKER_MODULES = (*WORKER_MODULES, __name__)
#: The same for a baseline (:data:`~uavexp.config.BASELINES`): without torch and SB3, which it does not run.
BASELINE_WORKER_MODULES = tuple(m for m in EVAL_WORKER_MODULES if m != "uavexp.agents.learned")


def eval_worker_modules(cfg: ExperimentConfig) -> tuple[str, ...]:
    """What the forkserver of an evaluation of ``cfg`` imports for its workers.

    >>> "uavexp.agents.learned" in eval_worker_modules(ExperimentConfig(policy="heuristic"))
    False
    """
    return BASELINE_WORKER_MODULES if cfg.policy in BASELINES else EVAL_WORKER_MODULES


def eval_policy(cfg: ExperimentConfig, model_path: str | None, algo: str) -> tuple[Any, ExperimentConfig, str]:
    """The policy that ``uavexp-eval`` evaluates, the config of the env it runs in, and its name in the run's
    name: a baseline, a model file (``model_path``, of algorithm ``algo``), or the shipped policy."""
    from uavexp.agents import ClimbCruisePolicy, RandomPolicy
    from uavexp.agents.oracle import OraclePolicy

    if cfg.policy == "random":
        return RandomPolicy(cfg.seed), cfg, "random"
    if cfg.policy == "heuristic":
        return ClimbCruisePolicy(cfg.sim()), cfg, "heuristic"
    if cfg.policy == "oracle":
        return OraclePolicy(), cfg, "oracle"
    # Only a learned policy needs torch and SB3 (about 1.5 s of imports that a baseline's job goes without).
    from uavexp.agents.learned import load_model
    from uavexp.envs.sb3 import UAVNavVecEnv

    if model_path is not None:
        space = UAVNavVecEnv(1, config=cfg.sim()).observation_space  # what the model must fit
        source = f"run-{cfg.run[:8]}" if cfg.run else Path(model_path).stem
        return load_model(model_path, algo=algo, observation_space=space, inference=True), cfg, source
    # Nothing named: the policy shipped in the package, in the env it was trained for.
    from uavexp.policies import load_policy

    shipped = load_policy()
    return shipped.model, cfg.in_env_of(shipped.config), "shipped"


class EvalPolicy(PolicyRef):
    """The policy of ``uavexp-eval`` as its worker processes receive it: the config, model file and algorithm it
    is loaded from (:func:`eval_policy`); each process loads it once, on ``threads`` torch threads."""

    def __init__(
        self, cfg: ExperimentConfig, model_path: str | None, algo: str, threads: int | None, jobs: int
    ) -> None:
        super().__init__()
        self.cfg, self.model_path, self.algo, self.threads, self.jobs = cfg, model_path, algo, threads, jobs
        self.stochastic = cfg.policy == "random"  # its draws depend on the batching: one process runs it

    def describe(self) -> tuple[Any, ExperimentConfig, str]:
        """The policy, the config of the env it runs in, and its name in the run's name (kept for :meth:`load`)."""
        from uavexp.runtime import set_threads

        if self.cfg.policy not in BASELINES:  # a baseline runs no torch: its job need not import it
            set_threads(self.threads, self.jobs)
        policy, env_cfg, source = eval_policy(self.cfg, self.model_path, self.algo)
        self.keep(policy)
        return policy, env_cfg, source

    def build(self) -> Any:
        return self.describe()[0]


def load_eval_policy(ref: EvalPolicy) -> tuple[ExperimentConfig, str]:
    """In a worker: load and check the policy (a file that is no model raises here); its env's config and name."""
    import uavexp.report.replays  # noqa: F401  (matplotlib, while the job's process opens the store)

    _, env_cfg, source = ref.describe()
    return env_cfg, source
