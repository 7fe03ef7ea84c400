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
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import OmegaConf

from uavexp import api, tracking
from uavexp.apps.space import Param, load_space, spaces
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
#: The algorithm preset a study of ``--algo NAME`` starts from (trial 0's values), where it is not
#: ``conf/algo/NAME.yaml``: PPO's is the recipe's, so that a study keeps it unless it finds better.
START = {"ppo": "ppo_tuned"}
#: Trials that run all their seeds before the median pruner may stop one.
PRUNE_AFTER_TRIALS = 4
#: What a trial sets for itself (its seeds, evaluation, replays, tracking): the best config leaves them to the
#: test protocol's defaults.
_TRIAL_KEYS = ("seed", "eval", "render", "tracking")
#: What the best config must reproduce of a trial's config.
_TRAINED = ("world", "energy", "reward", "selector", "algo", "train", "resources")


def trial_overrides(values: dict[str, Any]) -> list[str]:
    """Overrides of a trial's sampled values: a config key as ``++key=value`` (set, or added where the algorithm's
    preset leaves it to SB3's default: ``algo.kwargs`` of ``conf/algo/a2c.yaml`` is empty), a group as ``group=name``.

    >>> trial_overrides({"algo.kwargs.learning_rate": 0.0003, "algo.kwargs.n_epochs": 4, "reward": "paper"})
    ['++algo.kwargs.learning_rate=0.0003', '++algo.kwargs.n_epochs=4', 'reward=paper']
    """
    return [f"++{o}" if "." in o.partition("=")[0] else o for o in api.overrides_of(**values)]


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


def continued_seed(seed: int, trials: int) -> int:
    """The TPE sampler's seed for a study continued with ``trials`` trials stored (any state): ``seed + trials``
    (mod 2**32). A new process seeded as the first one would draw the first process's startup samples again,
    so a study continued in another session repeated its first trials; seeded by what it holds, a continuation
    draws new values, and the same ones again from the same stored state.

    >>> continued_seed(0, 7), continued_seed(2**32 - 1, 1)
    (7, 0)
    """
    return (seed + trials) % 2**32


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
        # Each value with one seed: a job's seed is checked above and composes alike with every value.
        for p in self.space:
            for v in p.examples():
                api.config(self.job_overrides({p.key: v}, self.args.seeds[0], "check"))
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
            for k, seed in enumerate(self.args.seeds):
                out_dir = self.out / "trials" / f"{trial.number:03d}" / f"s{seed}"
                overrides = self.job_overrides(values, seed, run.run_id)
                records = api.train(overrides, out_dir=out_dir)
                by_family = self.family_rates(overrides, records.attrs["model"])
                for family, rate in by_family.items():
                    run.log_metric(f"tune/completion_{family}_s{seed}", rate)
                    trial.set_user_attr(f"completion_{family}_s{seed}", rate)
                rates.append(sum(by_family.values()) / len(by_family) if by_family else _completion(records))
                run.log_metric(f"tune/completion_s{seed}", rates[-1])
                # Pruning on the seeds' running mean: a trial below the median of the earlier trials' after
                # as many seeds stops there (Optuna's MedianPruner).
                trial.report(sum(rates) / len(rates), step=k)
                if k + 1 < len(self.args.seeds) and trial.should_prune():
                    run.set_tag("uavexp.pruned", f"after {k + 1} of {len(self.args.seeds)} seeds")
                    status = "FINISHED"
                    import optuna

                    raise optuna.TrialPruned()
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

    def family_rates(self, overrides: list[str], model_path: str) -> dict[str, float]:
        """Completion of the trained model on each family of ``train.worlds`` (none without a mixture): the
        family's own obstacle count, ``--eval-episodes`` tuning worlds from ``--eval-seed``."""
        cfg = api.config(overrides)
        if not cfg.train.worlds:
            return {}
        from uavexp.agents.learned import load_model
        from uavexp.experiment.evaluate import evaluate
        from uavexp.sim.config import family_world

        sim = cfg.sim()
        model = load_model(model_path, algo=cfg.algo.name, inference=True)
        rates = {}
        for family in cfg.train.worlds:
            world = family_world(family, sim.world)
            records = evaluate(
                model,
                dataclasses.replace(sim, world=world),
                [world.n_obstacles],
                self.args.eval_episodes,
                self.args.eval_seed,
            )
            rates[family] = _completion(records)
        return rates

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
            "prune": self.args.prune,
        }
        setup = json.loads(json.dumps(setup))  # tuples as lists, as a stored study gives them back
        try:
            study = optuna.create_study(
                study_name=self.args.study,
                storage=storage,
                load_if_exists=storage is not None,
                direction="maximize",
                sampler=optuna.samplers.TPESampler(seed=self.args.sampler_seed),
                pruner=optuna.pruners.MedianPruner(n_startup_trials=PRUNE_AFTER_TRIALS)
                if self.args.prune
                else optuna.pruners.NopPruner(),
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
        if study.trials:  # a continued study: draw on, rather than replay the first process's draws
            study.sampler = optuna.samplers.TPESampler(seed=continued_seed(self.args.sampler_seed, len(study.trials)))
        return study

    def incumbent(self) -> dict[str, Any]:
        """Trial 0 of every study: the values the algorithm's preset trains with before tuning (SB3's default
        where the preset leaves a key), so that the tuned values are no worse on the tuning worlds than the
        untuned ones. ValueError names a key whose value lies outside the search space."""
        import inspect

        from uavexp.agents import registry

        cfg = api.config(self.base)
        node = OmegaConf.structured(cfg)
        algo = registry.spec(cfg.algo.name).load_class()
        defaults = {  # the constructors' defaults: the algorithm's, and its policy's for policy_kwargs
            f"algo.kwargs.{prefix}{name}": p.default
            for prefix, cls in (("", algo), ("policy_kwargs.", algo.policy_aliases.get(cfg.algo.policy)))
            if cls is not None
            for name, p in inspect.signature(cls.__init__).parameters.items()
            if p.default is not inspect.Parameter.empty
        }
        values: dict[str, Any] = {}
        for p in self.space:
            value = OmegaConf.select(node, p.key, default=None)
            if value is None:
                value = defaults.get(p.key)
            inside = value in p.choices if p.choices else value is not None and p.low <= value <= p.high
            if not inside:
                raise ValueError(f"invalid search space entry {p.key!r}: the preset's value {value!r} lies outside it")
            values[p.key] = value
        return values

    def run(self) -> int:
        from uavexp.runtime import interrupts_as_keyboard_interrupt

        study = self._study()
        if self.args.algo is not None and not study.trials:
            study.enqueue_trial(self.incumbent())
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
        import optuna

        done = [
            t
            for t in study.trials
            if t.state == optuna.trial.TrialState.COMPLETE and t.value is not None and not math.isnan(t.value)
        ]
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / "trials.csv"  # one row per trial: the sampled values, the objective, the state
        study.trials_dataframe().to_csv(path, index=False)
        self.study_run.log_artifact(path)
        if not done:
            return
        best = study.best_trial
        per = "family of train.worlds" if api.config(self.base).train.worlds else "obstacle count"
        self.study_run.log_metric("tune/best_objective", best.value)
        self.study_run.set_tag("uavexp.best_trial_run", best.user_attrs.get("mlflow_run_id", ""))
        header = (
            f"# Written by uavexp-tune: study {study.study_name!r}, best trial {best.number} of "
            f"{len(study.trials)} ({len(done)} complete), "
            f"mean completion {best.value:.3f}\n# on seeds {list(self.args.seeds)}, tuning worlds from "
            f"eval.seed={self.args.eval_seed} ({self.args.eval_episodes} per {per}); MLflow run "
            f"{self.study_run.run_id}.\n# Train it: uavexp-train --config-dir {self.out} +experiment=tuned"
        )
        target = write_best(self.out, [*self.base, *trial_overrides(best.params)], header)
        self.study_run.log_artifact(target)
        algo = compose_best(self.out).algo
        preset = self.out / "algo" / f"{algo.name}_tuned.yaml"
        preset.parent.mkdir(parents=True, exist_ok=True)
        body = OmegaConf.to_yaml(OmegaConf.create(dataclasses.asdict(algo)))
        preset.write_text(f"{header.split(chr(10) + '# Train it')[0]}\n{body}")
        self.study_run.log_artifact(preset, "algo")
        print(f"the tuned algorithm: {preset} (a conf/algo preset)")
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
    p.add_argument(
        "--algo",
        default=None,
        help="algorithm to tune: trial 0 is conf/algo/ALGO.yaml's values (PPO: ppo_tuned's), the others search "
        "conf/tune/ALGO.yaml "
        f"({', '.join(spaces())}; default: the config's algo with PPO's space)",
    )
    p.add_argument("--space", default=None, help="search space YAML (default: the shipped one of --algo)")
    p.add_argument(
        "--no-prune",
        dest="prune",
        action="store_false",
        help=f"run every seed of every trial (default: Optuna's median pruner after the first seed, from trial "
        f"{PRUNE_AFTER_TRIALS + 1})",
    )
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
    base = ([f"algo={START.get(args.algo, args.algo)}"] if args.algo else []) + list(args.overrides)
    if args.config_dir is not None:
        base.append(f"hydra.searchpath=['file://{Path(args.config_dir).absolute()}']")
    try:
        tuner = Tuner(args, base, load_space(args.space, args.algo))
        tuner.check()
        return tuner.run()
    except ValueError as e:
        die(PROG, one_line(e))
    return 2


if __name__ == "__main__":
    sys.exit(main())
