"""Every config group option and every experiment composes and type-checks; bad values name their key."""

from __future__ import annotations

import dataclasses
from importlib import resources

import pytest
from runner_helpers import run_cli

from uavexp.cli import compose, expand_sweep
from uavexp.config import ExperimentConfig, to_typed

GROUPS = ("world", "energy", "reward", "selector", "algo", "train", "eval", "tracking", "experiment")


def options(group: str) -> list[str]:
    folder = resources.files("uavexp.conf") / group
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


@pytest.mark.parametrize("group", GROUPS)
def test_every_option_composes(group):
    opts = options(group)
    assert opts, f"no options in conf/{group}"
    for opt in opts:
        override = f"+experiment={opt}" if group == "experiment" else f"{group}={opt}"
        cfg = to_typed(compose("config", [override]))
        assert isinstance(cfg, ExperimentConfig)


def test_expected_options_exist():
    assert {"open", "urban5", "urban10"} <= set(options("world"))
    assert {"paper", "lipo4s", "literal"} <= set(options("energy"))
    assert {"paper", "shaped"} <= set(options("reward"))
    assert {"ppo", "ppo_tuned", "a2c", "dqn"} <= set(options("algo"))
    assert {"paper_table2", "reward_ablation"} <= set(options("experiment"))


def test_defaults_and_documented_keys():
    cfg = to_typed(compose("config", []))
    assert cfg.eval.obstacles == [0, 5, 10] and cfg.eval.episodes == 1000
    assert cfg.world.n_obstacles == 5 and cfg.tracking.uri is None
    assert cfg.seed * 10_000 + cfg.train.n_envs < cfg.eval.seed  # training seeds held out from test seeds


def test_paper_table2_is_the_literal_reproduction():
    cfg = to_typed(compose("config", ["+experiment=paper_table2"]))
    assert cfg.algo.name == "ppo" and cfg.algo.kwargs == {}  # SB3 defaults
    assert cfg.reward.terms == {"distance": 0.025, "proximity": 1.0, "collision": 100.0}  # eq. 10 only
    assert cfg.world.n_obstacles == 5 and cfg.eval.obstacles == [0, 5, 10] and cfg.eval.episodes == 1000
    assert cfg.tracking.experiment == "paper_table2"


def test_reward_files_replace_terms_instead_of_merging():
    shaped = to_typed(compose("config", ["reward=shaped"])).reward.terms
    assert "distance" not in shaped and "proximity" not in shaped
    added = to_typed(compose("config", ["reward=paper", "+reward.terms.success=50"])).reward.terms
    assert added["success"] == 50 and added["distance"] == 0.025


def test_sweep_expansion():
    jobs = expand_sweep(["reward=paper,shaped", "seed=0,1,2", "train.timesteps=10"])
    assert len(jobs) == 6 and ["reward=shaped", "seed=2", "train.timesteps=10"] in jobs


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("world.obstacle_size_min_m=-5", "world.obstacle_size_min_m"),
        ("eval.obstacles=[0,100000]", "eval.obstacles"),
        ("energy.battery_preset=aa", "energy.battery_preset"),
        ("selector.metric=l3", "selector.metric"),
        ("algo.kwargs.gamma=2.0", "algo.kwargs.gamma"),
        ("+reward.terms.bogus=1", "reward.terms"),
    ],
)
def test_values_are_checked_for_meaning(override, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        to_typed(compose("config", [override]))


@pytest.mark.e2e
def test_cfg_job_prints_the_resolved_config(tmp_path):
    proc = run_cli("uavexp-train", ["--cfg", "job", "world=urban10"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "n_obstacles: 10" in proc.stdout and "battery_preset: paper" in proc.stdout


@pytest.mark.parametrize("algo", ["ppo", "a2c", "dqn"])
def test_the_algo_arguments_read_from_sb3s_source_are_its_constructors(algo):
    import inspect

    from uavexp.agents.registry import algo_class, constructor_arguments

    assert constructor_arguments(algo) == tuple(inspect.signature(algo_class(algo).__init__).parameters)


@pytest.mark.e2e
def test_checking_the_default_config_imports_neither_torch_nor_mlflow():
    import subprocess
    import sys

    code = (
        "import sys; from uavexp.cli import check_command_line; "
        "check_command_line('uavexp-train', 'config', ['algo.kwargs.n_steps=64']); "
        "print(sorted(m for m in ('torch', 'mlflow', 'stable_baselines3') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("group", ["world", "energy", "reward", "selector"])
def test_every_conf_preset_is_the_env_preset_of_the_same_name(group):
    """``uavexp-train <group>=NAME`` (Hydra) and ``gym.make(..., <group>=NAME)`` read one file to the same values."""
    import gymnasium as gym

    import uavexp  # noqa: F401  (registers the env)
    from uavexp.sim import presets
    from uavexp.sim.config import make_config

    assert presets.names(group) == tuple(options(group))
    # setting=paper: the observation fields' defaults, which gym.make's env has without a setting.
    for name in options(group):
        composed = getattr(to_typed(compose("config", [f"{group}={name}", "setting=paper"])), group)
        assert make_config(**{group: name}).to_dict()[group] == dataclasses.asdict(composed), name
        env = gym.make("uavexp/UAVNav-v0", **{group: name})
        assert getattr(env.unwrapped.sim.config, group) == composed, name
        env.close()


@pytest.mark.parametrize("world", options("world"))
def test_uavexp_train_world_name_and_gym_make_world_name_build_the_same_env(world):
    """One meaning per preset name: ``uavexp-train world=W setting=S`` and ``gym.make(..., world=W, setting=S)``
    build the same simulation, for every world preset and every information setting; without a setting on either
    side, the CLI's is the recipe's (conf/config.yaml) and the env's the fields' defaults (``setting=paper``)."""
    import gymnasium as gym

    import uavexp  # noqa: F401  (registers the env)
    from uavexp.sim import presets

    def env_of(**kwargs):
        env = gym.make("uavexp/UAVNav-v0", **kwargs)
        try:
            return env.unwrapped.sim.config
        finally:
            env.close()

    assert presets.names("setting") == tuple(options("setting"))
    for setting in options("setting"):
        cli = to_typed(compose("config", [f"world={world}", f"setting={setting}"])).sim()
        assert env_of(world=world, setting=setting, energy=cli.energy, reward=cli.reward) == cli, setting
    default = to_typed(compose("config", [f"world={world}"])).sim()
    assert default == to_typed(compose("config", [f"world={world}", "setting=recipe"])).sim()
    assert env_of(world=world) == env_of(world=world, setting="paper")
    assert env_of(world=world, setting="recipe", reward="shaped_charge") == default


def test_a_setting_sets_the_selector_unless_one_is_given_and_an_explicit_field_wins_in_both_places():
    from uavexp.sim.config import make_config

    cli = to_typed(compose("config", ["setting=map_free", "selector=paper", "world.observation=guided"])).sim()
    env = make_config(setting="map_free", selector="paper", observation="guided")
    assert (cli.selector, cli.world.observation, cli.world.near_field_m) == (env.selector, "guided", 30.0)
    assert make_config(setting="map_aware").world.observation == "guided"
    with pytest.raises(ValueError, match=r"invalid setting='nope': valid settings are map_aware, map_free, paper"):
        make_config(setting="nope")


def test_an_unknown_env_preset_names_the_valid_ones():
    from uavexp.sim.config import make_config

    with pytest.raises(ValueError, match=r"invalid reward='nope': valid presets are .*progress_only"):
        make_config(reward="nope")
    with pytest.raises(ValueError, match=r"invalid world='nope': valid presets are .*urban10"):
        make_config(world="nope")


def test_the_generalist_study_sweeps_the_generalist_and_each_family_left_out():
    from omegaconf import OmegaConf

    study = OmegaConf.load(resources.files("uavexp.conf") / "experiment" / "generalist.yaml")
    params = [f"{k}={v}" for k, v in study.hydra.sweeper.params.items()]
    jobs = expand_sweep(["+experiment=generalist", *params])
    assert len(jobs) == 3 * 9  # 3 seeds of the generalist and of each of the eight families left out
    left_out = set()
    for job in (j for j in jobs if "seed=0" in j):  # the seed changes no other value: one seed's nine jobs
        cfg = to_typed(compose("config", job))
        assert cfg.algo.name == "ppo" and cfg.world.observation == "memory" and cfg.eval.seed == 8_000_000
        assert len(cfg.train.families) == len(cfg.train.worlds) - (cfg.train.leave_out is not None)
        left_out.add(cfg.train.leave_out)
    assert left_out == {None, *study.train.worlds}


def test_leave_out_must_name_a_family_of_the_mixture():
    with pytest.raises(ValueError, match=r"invalid train.leave_out='nope': must be a family of train.worlds"):
        to_typed(compose("config", ["+experiment=generalist", "train.leave_out=nope"]))
    with pytest.raises(ValueError, match=r"train\.worlds is empty"):
        to_typed(compose("config", ["train.leave_out=urban5"]))


def test_a_warm_start_names_its_teacher_fits_the_budget_and_trains_a_feed_forward_actor_critic():
    cfg = to_typed(compose("config", ["train.warm_start=heuristic", "algo=a2c", "train.warm_start_steps=4096"]))
    assert (cfg.train.warm_start, cfg.train.warm_start_steps, cfg.train.warm_start_epochs) == ("heuristic", 4096, 30)
    with pytest.raises(ValueError, match=r"invalid train.warm_start='oracle': valid values are none, heuristic"):
        to_typed(compose("config", ["train.warm_start=oracle"]))
    with pytest.raises(ValueError, match=r"invalid train.warm_start='heuristic': .* algo 'dqn' has none"):
        to_typed(compose("config", ["train.warm_start=heuristic", "algo=dqn"]))
    with pytest.raises(
        ValueError, match=r"invalid train.warm_start_steps=4096: must be below train.timesteps \(2048\)"
    ):
        to_typed(
            compose("config", ["train.warm_start=heuristic", "train.warm_start_steps=4096", "train.timesteps=2048"])
        )
    assert (
        to_typed(compose("config", ["train.warm_start_steps=4096", "train.timesteps=2048"])).train.warm_start == "none"
    )


def test_a_model_tested_in_another_world_keeps_the_observation_it_was_trained_on():
    from uavexp import api

    trained = api.config(["setting=map_free", "world=urban5", "world.observation=memory", "world.memory_steps=16"])
    here = api.config(["setting=map_free", "world=grid_city"])
    tested = here.in_env_of(trained, keep={"world"})
    assert (tested.world.layout, tested.world.n_obstacles) == ("grid", 40)  # the world the command names
    assert (tested.world.observation, tested.world.memory_steps) == ("memory", 16)  # the model's inputs
    assert here.in_env_of(trained).world == trained.world  # without a world named: the run's own
