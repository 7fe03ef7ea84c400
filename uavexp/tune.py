"""``uavexp-tune``: hyperparameter search with Optuna, every trial a tracked MLflow run.

A trial samples a value for each key of the search space (``conf/tune/ppo.yaml``
by default), trains one run per tuning seed with those values, and scores the
mean completion rate of those runs on the tuning evaluation worlds. Tuning
seeds and worlds are kept apart from the test protocol's: training seeds
``50, 51`` (worlds from 500,000; the recipe's test seeds are 0–4) and
evaluation worlds from ``eval.seed=2000000`` (the test worlds start at
1,000,000). Nothing tuned ever sees a test world.

In MLflow (``tracking.experiment``, ``tune`` by default): one run for the study
(kind ``tune``), a child run per trial (kind ``trial``: the sampled values as
params, the metric ``tune/objective``), and under each trial its training runs,
the very runs of ``uavexp-train``. The best trial is written out as an
experiment file that ``uavexp-train`` composes::

    uavexp-tune --trials 20 train.timesteps=200000
    uavexp-train --config-dir outputs/tune/<study> +experiment=tuned

Trials run one after another in this process; ``--storage sqlite:///study.db``
keeps the study, so that a second command continues it (``--study NAME``).

Why not ``hydra/sweeper=optuna``: hydra-optuna-sweeper 1.3.0 requires
optuna < 3 (pip resolves 2.10.1, from 2021), which cannot share an
environment with a current Optuna; its trial is one job (one seed), and it
writes the best values as ``optimization_results.yaml``, not a config.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import uuid
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import OmegaConf

from uavexp import api, tracking
from uavexp.cli import die, one_line
from uavexp.cli.experiment_file import write_experiment
from uavexp.config import ExperimentConfig

PROG = "uavexp-tune"
#: Training seeds of tuning: apart from the test protocol's 0–4 (their worlds start at seed * 10000).
TUNE_SEEDS = (50, 51)
#: The recipe's test seeds (experiments/recipe.yaml and RESULTS.md): never tuned on.
TEST_SEEDS = range(5)
#: Evaluation worlds of tuning: apart from the test worlds (eval.seed 1000000 and up).
TUNE_EVAL_SEED = 2_000_000
#: What a trial sets for itself (its seeds, evaluation, replays, tracking): the best config leaves them to the
#: test protocol's defaults.
_TRIAL_KEYS = ("seed", "eval", "render", "tracking")
#: What the best config must reproduce of a trial's config.
_TRAINED = ("world", "energy", "reward", "selector", "algo", "train", "resources")


@dataclasses.dataclass(frozen=True)
class Param:
    """One key of the search space: a range (``low``, ``high``, ``log``) or a list of ``choices``."""

    key: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: Any) -> Any:
        if self.choices:
            return trial.suggest_categorical(self.key, list(self.choices))
        assert self.low is not None and self.high is not None
        if isinstance(self.low, int) and isinstance(self.high, int):
            return trial.suggest_int(self.key, self.low, self.high, log=self.log)
        return trial.suggest_float(self.key, float(self.low), float(self.high), log=self.log)

    def examples(self) -> list[Any]:
        """Values to check the key with before any trial runs."""
        return list(self.choices) if self.choices else [self.low, self.high]


def load_space(path: str | Path | None) -> list[Param]:
    """The search space of a YAML file (``None``: the shipped ``conf/tune/ppo.yaml``); ValueError names a bad entry.

    >>> [p.key for p in load_space(None)][:2]
    ['algo.kwargs.learning_rate', 'algo.kwargs.n_epochs']
    """
    if path is None:
        text = resources.files("uavexp.conf").joinpath("tune/ppo.yaml").read_text()
    else:
        try:
            text = Path(path).read_text()
        except OSError as e:
            raise ValueError(f"invalid --space {str(path)!r}: {e.strerror}") from None
    try:
        raw = OmegaConf.to_container(OmegaConf.create(text))
    except Exception as e:  # YAML and OmegaConf parse errors
        raise ValueError(f"invalid --space {str(path)!r}: not a YAML mapping ({one_line(e)})") from None
    if not isinstance(raw, dict) or not raw:
        raise ValueError(f"invalid --space {str(path)!r}: expected a mapping of config keys to ranges or choices")
    space = []
    for key, spec in raw.items():
        where = f"search space entry {key!r}"
        if not isinstance(spec, dict) or not (set(spec) <= {"low", "high", "log", "choices"}):
            raise ValueError(f"invalid {where}: {spec!r}; expected {{low, high[, log]}} or {{choices: [...]}}")
        if "choices" in spec:
            if set(spec) != {"choices"} or not isinstance(spec["choices"], list) or not spec["choices"]:
                raise ValueError(f"invalid {where}: choices must be a non-empty list, alone")
            space.append(Param(str(key), choices=tuple(spec["choices"])))
            continue
        low: Any  # numbers once the check below passes (mypy cannot see through all())
        high: Any
        low, high, log = spec.get("low"), spec.get("high"), spec.get("log", False)
        numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high))
        if not numbers or not low < high or not isinstance(log, bool) or (log and low <= 0):
            raise ValueError(f"invalid {where}: {spec!r}; needs numbers low < high (low > 0 with log: true)")
        space.append(Param(str(key), low=low, high=high, log=log))
    return space


def trial_overrides(values: dict[str, Any]) -> list[str]:
    """``key=value`` overrides of a trial's sampled values.

    >>> trial_overrides({"algo.kwargs.learning_rate": 0.0003, "algo.kwargs.n_epochs": 4})
    ['algo.kwargs.learning_rate=0.0003', 'algo.kwargs.n_epochs=4']
    """
    return api.overrides_of(**values)


def write_best(out_dir: Path, overrides: Sequence[str], header: str) -> Path:
    """Write ``out_dir/experiment/tuned.yaml`` of a trial's ``overrides`` (the command's and the sampled values),
    without what a trial sets for itself (seeds, evaluation, replays, tracking)."""
    return write_experiment(out_dir, overrides, header, leave_out=_TRIAL_KEYS, name="tuned")


def compose_best(out_dir: Path) -> ExperimentConfig:
    """The config ``uavexp-train --config-dir out_dir +experiment=tuned`` trains."""
    return api.config([f"hydra.searchpath=['file://{out_dir}']", "+experiment=tuned"])


def _completion(records: pd.DataFrame) -> float:
    return float((records["outcome"] == "success").mean())


def _differences(a: ExperimentConfig, b: ExperimentConfig) -> list[str]:
    return [name for name in _TRAINED if getattr(a, name) != getattr(b, name)]


class Tuner:
    """One study: samples trials, trains and scores them, logs each to MLflow."""

    def __init__(self, args: argparse.Namespace, base: list[str], space: list[Param]) -> None:
        self.args, self.base, self.space = args, base, space
        self.out = Path(args.out).absolute()
        self.client: Any = None
        self.study_run: tracking.Run | None = None

    def job_overrides(self, values: dict[str, Any], seed: int, parent: str) -> list[str]:
        return [
            *self.base,
            *trial_overrides(values),
            f"seed={seed}",
            f"eval.seed={self.args.eval_seed}",
            f"eval.episodes={self.args.eval_episodes}",
            f"tracking.experiment={self.args.experiment}",
            f"tracking.parent_run={parent}",
        ]

    def check(self) -> None:
        """Before anything is tracked: every job a trial could run composes (each key at its ends or choices),
        tuning never touches the test worlds, and the best config would train what the trials trained."""
        # The test protocol's worlds: the default one's (eval.seed, eval.episodes) and this command's.
        protocols = [api.config().eval, api.config(self.base).eval]
        test_worlds = (min(e.seed for e in protocols), max(e.seed + e.episodes for e in protocols))
        tune_worlds = (self.args.eval_seed, self.args.eval_seed + self.args.eval_episodes)
        if tune_worlds[0] < test_worlds[1] and test_worlds[0] < tune_worlds[1]:
            raise ValueError(
                f"invalid --eval-seed {self.args.eval_seed}: tuning worlds {tune_worlds[0]}..{tune_worlds[1] - 1} "
                f"overlap the test worlds {test_worlds[0]}..{test_worlds[1] - 1} (eval.seed, eval.episodes)"
            )
        for seed in self.args.seeds:
            cfg = api.config(self.job_overrides({}, seed, "check"))
            lo, hi = seed * 10_000, seed * 10_000 + cfg.train.n_envs
            if seed in TEST_SEEDS or (lo < test_worlds[1] and test_worlds[0] < hi):
                raise ValueError(
                    f"invalid --seeds {seed}: a test seed (0-4) or training worlds {lo}..{hi - 1} in the test worlds"
                )
        tracking.check_uri(cfg.tracking.uri)
        for p in self.space:
            for v in p.examples():
                for seed in self.args.seeds:
                    api.config(self.job_overrides({p.key: v}, seed, "check"))
        example = {p.key: p.examples()[0] for p in self.space}
        trial = api.config(self.job_overrides(example, self.args.seeds[0], "check"))
        with tempfile.TemporaryDirectory() as tmp:
            write_best(Path(tmp), [*self.base, *trial_overrides(example)], "# check")
            try:
                best = compose_best(Path(tmp))
            except ValueError as e:
                raise ValueError(f"the best config of these overrides would not compose: {one_line(e)}") from None
        if diff := _differences(trial, best):
            raise ValueError(
                f"the best config of these overrides would train other {', '.join(diff)} settings than the trials"
            )

    def objective(self, trial: Any) -> float:
        values = {p.key: p.suggest(trial) for p in self.space}
        assert self.study_run is not None
        run: tracking.Run | None = None
        status = "FAILED"
        try:
            run = tracking.start_run(
                self.client,
                self.args.experiment,
                f"trial-{trial.number}",
                "trial",
                tags={"mlflow.parentRunId": self.study_run.run_id, "uavexp.trial": str(trial.number)},
                params={**values, "tune.seeds": ",".join(map(str, self.args.seeds))},
            )
            trial.set_user_attr("mlflow_run_id", run.run_id)
            rates = []
            for seed in self.args.seeds:
                out_dir = self.out / "trials" / f"{trial.number:03d}" / f"s{seed}"
                records = api.train(self.job_overrides(values, seed, run.run_id), out_dir=out_dir)
                rates.append(_completion(records))
                run.log_metric(f"tune/completion_s{seed}", rates[-1])
            score = sum(rates) / len(rates)
            run.log_metric("tune/objective", score)
            status = "FINISHED"
            return score
        except KeyboardInterrupt:
            status = "KILLED"
            raise
        finally:
            if run is not None:
                run.end(status)

    def _study(self) -> Any:
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        storage = self.args.storage
        if storage is not None and storage.startswith("sqlite:///"):
            Path(storage.removeprefix("sqlite:///")).absolute().parent.mkdir(parents=True, exist_ok=True)
        setup = {
            "base": self.base,
            "space": [dataclasses.asdict(p) for p in self.space],
            "seeds": list(self.args.seeds),
            "eval_seed": self.args.eval_seed,
            "eval_episodes": self.args.eval_episodes,
        }
        setup = json.loads(json.dumps(setup))  # tuples as lists, as a stored study gives them back
        try:
            study = optuna.create_study(
                study_name=self.args.study,
                storage=storage,
                load_if_exists=storage is not None,
                direction="maximize",
                sampler=optuna.samplers.TPESampler(seed=self.args.sampler_seed),
            )
        except Exception as e:  # a bad URL, an unreachable database, a study of another direction
            raise ValueError(f"invalid --storage {storage!r}: {one_line(e)}") from None
        stored = study.user_attrs.get("uavexp.setup")
        if stored is None:
            study.set_user_attr("uavexp.setup", setup)
        elif stored != setup:
            changed = [k for k in setup if stored.get(k) != setup[k]]
            raise ValueError(
                f"invalid --study {self.args.study!r}: it was started with other {', '.join(changed)}; "
                "continue it with the same command, or start a new study"
            )
        return study

    def run(self) -> int:
        from uavexp.runtime import interrupts_as_keyboard_interrupt

        study = self._study()
        cfg = api.config([*self.base, f"tracking.experiment={self.args.experiment}"])
        self.client = tracking.connect(cfg.tracking.uri)
        self.study_run = tracking.start_run(
            self.client,
            self.args.experiment,
            f"tune-{study.study_name}",
            "tune",
            tags={"uavexp.overrides": " ".join(self.base)},
            params={
                "tune.trials": self.args.trials,
                "tune.seeds": ",".join(map(str, self.args.seeds)),
                "tune.eval_seed": self.args.eval_seed,
                "tune.eval_episodes": self.args.eval_episodes,
                "tune.sampler_seed": self.args.sampler_seed,
                "tune.space": ", ".join(p.key for p in self.space),
            },
        )
        status = "FAILED"
        try:
            with interrupts_as_keyboard_interrupt():  # SIGTERM (a scheduler's) too
                study.optimize(self.objective, n_trials=self.args.trials)
            status = "FINISHED"
        except KeyboardInterrupt:
            status = "KILLED"
            print(f"{PROG}: interrupted; study run {self.study_run.run_id} marked KILLED", file=sys.stderr)
            return 130
        finally:
            try:
                self._finish(study)
            finally:
                self.study_run.end(status)
        return 0

    def _finish(self, study: Any) -> None:
        assert self.study_run is not None  # run() started it
        done = [t for t in study.trials if t.value is not None and not math.isnan(t.value)]
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "trials.csv"
            study.trials_dataframe().to_csv(path, index=False)
            self.study_run.log_artifact(path)
        if not done:
            return
        best = study.best_trial
        self.study_run.log_metric("tune/best_objective", best.value)
        self.study_run.set_tag("uavexp.best_trial_run", best.user_attrs.get("mlflow_run_id", ""))
        header = (
            f"# Written by uavexp-tune: study {study.study_name!r}, best trial {best.number} of {len(done)}, "
            f"mean completion {best.value:.3f}\n# on seeds {list(self.args.seeds)}, tuning worlds from "
            f"eval.seed={self.args.eval_seed} ({self.args.eval_episodes} per obstacle count); MLflow run "
            f"{self.study_run.run_id}.\n# Train it: uavexp-train --config-dir {self.out} +experiment=tuned"
        )
        target = write_best(self.out, [*self.base, *trial_overrides(best.params)], header)
        self.study_run.log_artifact(target)
        print(f"best trial {best.number}: mean completion {best.value:.3f} with {best.params}")
        print(f"best config: {target}\ntrain it: uavexp-train --config-dir {self.out} +experiment=tuned")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Hyperparameter search with Optuna; every trial an MLflow run; the best config written out.",
        epilog="Overrides are uavexp-train's (e.g. train.timesteps=200000 reward=shaped). "
        "Example: uavexp-tune --trials 20 train.timesteps=200000",
    )
    p.add_argument("overrides", nargs="*", help="config overrides of every trial's training runs")
    p.add_argument("--trials", type=int, default=20, help="trials to run (default 20)")
    p.add_argument("--seeds", type=int, nargs="+", default=list(TUNE_SEEDS), help="training seeds per trial")
    p.add_argument("--eval-seed", type=int, default=TUNE_EVAL_SEED, help="first tuning evaluation world")
    p.add_argument("--eval-episodes", type=int, default=200, help="tuning episodes per obstacle count")
    p.add_argument("--space", default=None, help="search space YAML (default: the shipped conf/tune/ppo.yaml)")
    p.add_argument("--config-dir", default=None, help="a directory of your own config groups, as uavexp-train's")
    p.add_argument("--study", default=None, help="Optuna study name (default: generated)")
    p.add_argument("--storage", default=None, help="Optuna storage URL, e.g. sqlite:///study.db (default: memory)")
    p.add_argument("--sampler-seed", type=int, default=0, help="seed of Optuna's TPE sampler")
    p.add_argument("--experiment", default="tune", help="MLflow experiment of the study (default: tune)")
    p.add_argument("--out", default=None, help="output directory (default: outputs/tune/<study>)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_intermixed_args(sys.argv[1:] if argv is None else argv)
    if args.trials < 1:
        die(PROG, f"invalid --trials {args.trials}: must be >= 1")
    if args.eval_episodes < 1:
        die(PROG, f"invalid --eval-episodes {args.eval_episodes}: must be >= 1")
    if len(set(args.seeds)) != len(args.seeds) or min(args.seeds) < 0:
        die(PROG, f"invalid --seeds {args.seeds}: distinct integers >= 0")
    if not 0 <= args.sampler_seed < 2**32:
        die(PROG, f"invalid --sampler-seed {args.sampler_seed}: an integer in [0, 2**32)")
    if args.study is None:
        args.study = f"study-{uuid.uuid4().hex[:8]}"
    if args.out is None:
        args.out = str(Path("outputs") / "tune" / args.study)
    if args.storage is None and Path(args.out).exists():
        die(PROG, f"invalid --out {args.out}: exists (a study in memory starts afresh); give a new --out or --study")
    base = list(args.overrides)
    if args.config_dir is not None:
        base.append(f"hydra.searchpath=['file://{Path(args.config_dir).absolute()}']")
    try:
        tuner = Tuner(args, base, load_space(args.space))
        tuner.check()
        return tuner.run()
    except ValueError as e:
        die(PROG, one_line(e))
    return 2


if __name__ == "__main__":
    sys.exit(main())
