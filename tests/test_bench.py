"""The benchmark commands run and print what they measured (no timing is asserted)."""

from __future__ import annotations

import re

import pytest

from uavexp.bench import main

#: Every test here starts processes, servers or trainings: the fast tier leaves them out.
pytestmark = pytest.mark.e2e


def test_env_benchmark_prints_a_row_per_obstacle_count(capsys):
    assert main(["env", "--obstacles", "0", "3", "--num-envs", "4", "--seconds", "0.05", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if re.match(r"\| \d+ \|", line)]
    assert [r.split("|")[1].strip() for r in rows] == ["0", "3"]
    assert all(r.rstrip(" |").endswith("x") for r in rows)


def test_env_benchmark_of_the_recipes_env_says_so(capsys):
    argv = ["env", "--recipe", "--obstacles", "2", "--num-envs", "4", "--seconds", "0.05", "--repeats", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "the default recipe's env: lookahead observation, planner selector" in out.splitlines()[0]
    assert [line.split("|")[1].strip() for line in out.splitlines() if re.match(r"\| \d+ \|", line)] == ["2"]


def test_env_benchmark_of_the_recipes_env_with_an_override_names_it(capsys):
    argv = ["env", "--recipe", "world.observation=guided", "--obstacles", "2", "--num-envs", "4", "--seconds", "0.05"]
    assert main([*argv, "--repeats", "1"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "env (world.observation=guided): guided observation, planner selector" in first
    for bad in (["env", "world.observation=guided"], ["env", "--recipe", "world.observation=nope"]):
        with pytest.raises(SystemExit) as e:
            main(bad)
        assert e.value.code == 2


def test_env_benchmark_of_world_families_prints_a_row_per_family_in_cpu_time(capsys):
    argv = ["env", "--worlds", "grid_city", "windy", "--cpu-time", "--num-envs", "4", "--seconds", "0.05"]
    assert main([*argv, "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "CPU time" in out.splitlines()[0]
    rows = [line.split("|")[1:3] for line in out.splitlines() if re.match(r"\| [a-z_]+ \| \d+ \|", line)]
    assert [(w.strip(), n.strip()) for w, n in rows] == [("grid_city", "40"), ("windy", "5")]
    with pytest.raises(SystemExit) as e:
        main(["env", "--worlds", "hurricane"])
    assert e.value.code == 2


def test_eval_benchmark_compares_one_at_a_time_with_batched(capsys):
    assert main(["eval", "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert "| one at a time |" in out and "| batched (500) |" in out and "batched / one at a time:" in out


SMALL_RECIPE = ["train.n_envs=4", "algo.kwargs.n_steps=32", "algo.kwargs.batch_size=64"]  # a short warm-up


def test_train_benchmark_compares_dummy_with_batched(capsys):
    assert main(["train", "--steps", "64", *SMALL_RECIPE]) == 0
    out = capsys.readouterr().out
    assert "with train.n_envs=4 algo.kwargs.n_steps=32" in out
    rows = [[c.strip() for c in line.split("|")[1:3]] for line in out.splitlines() if re.match(r"\| (Du|ba)", line)]
    assert rows == [
        ["DummyVecEnv of 4 single envs", "SB3's"],
        ["DummyVecEnv of 4 single envs", "uavexp's"],
        ["batched UAVNavVecEnv of 4", "uavexp's"],
    ]
    assert re.search(r"uavexp's PPO / DummyVecEnv, SB3's PPO: \d+\.\d\dx \(/ DummyVecEnv, uavexp's PPO: \d", out)


def test_train_benchmark_measures_each_thread_count_on_both_envs(capsys):
    import torch

    before = torch.get_num_threads()
    assert main(["train", *SMALL_RECIPE, "--steps", "64", "--torch-threads", "1", "2"]) == 0
    out = capsys.readouterr().out
    assert torch.get_num_threads() == before
    rows = [line for line in out.splitlines() if line.startswith("| DummyVecEnv") or line.startswith("| batched")]
    assert [r.split("|")[3].strip() for r in rows] == ["1", "1", "1", "2", "2", "2"]
    assert re.search(r"SB3's PPO \(1 torch thread\): \d+\.\d\dx", out)
    assert re.search(r"SB3's PPO \(2 torch threads\): \d+\.\d\dx", out)


def test_train_benchmark_with_stacked_seeds_adds_their_row_and_ratio(capsys):
    assert main(["train", "--steps", "64", "--torch-threads", "1", "--stack", "2", *SMALL_RECIPE]) == 0
    out = capsys.readouterr().out
    rows = [[c.strip() for c in line.split("|")[1:3]] for line in out.splitlines() if re.match(r"\| \d x ", line)]
    assert rows == [["2 x batched UAVNavVecEnv of 4", "uavexp's, seeds stacked"]]
    assert re.search(r"seeds stacked / batched, uavexp's PPO: \d+\.\d\dx \(/ DummyVecEnv, SB3's PPO: \d", out)


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--stack", "1"],
        ["train", "--stack", "2", "algo=a2c"],
        ["env", "--num-envs", "0"],
        ["eval", "--episodes", "0"],
        ["train", "--steps", "0"],
        ["train", "--torch-threads", "0"],
        ["train", "algo.kwargs.n_stepz=8"],
    ],
)
def test_bad_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2


@pytest.fixture
def one_torch_thread():
    """The new subcommands get ``--torch-threads 1``; restore the process's setting afterwards."""
    import torch

    before = torch.get_num_threads()
    yield ["--torch-threads", "1"]
    torch.set_num_threads(before)


def _sections(out: str) -> dict[str, list[list[str]]]:
    """Each ``## `` section's markdown table: the header row, then the data rows, as lists of cells."""
    tables: dict[str, list[list[str]]] = {}
    title = ""
    for line in out.splitlines():
        if line.startswith("## "):
            title = line[3:]
            tables[title] = []
        elif line.startswith("| ") and title:
            tables[title].append([c.strip() for c in line.strip().strip("|").split("|")])
    return tables


def test_scale_benchmark_prints_batch_size_and_obstacle_tables(capsys):
    from uavexp.bench.scale import max_obstacles

    fit = max_obstacles()
    assert fit >= 50  # the default obstacle sweep (up to 50) fits the default 1 km world
    argv = ["scale", "--batch-sizes", "1", "4", "--n-obstacles", "2", "--obstacles", "0", "3", str(fit + 1)]
    assert main([*argv, "--num-envs", "4", "--seconds", "0.01", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert f"takes at most {fit} obstacles" in out and f"{fit + 1} obstacles do not fit; measured {fit}" in out
    tables = _sections(out)
    by_batch = tables["Env steps/s against batch size B (2 obstacles)"]
    assert by_batch[0] == ["batch size B", "env steps/s", "µs per world step", "speedup over B=1"]
    assert [r[0] for r in by_batch[1:]] == ["1", "4"] and by_batch[1][3] == "1.0x"
    by_obstacles = tables["Env steps/s against obstacle count N (B = 4)"]
    assert by_obstacles[0] == ["obstacles N", "env steps/s", "µs per world step", "cost / N=0"]
    assert [r[0] for r in by_obstacles[1:]] == ["0", "3", str(fit)] and by_obstacles[1][3] == "1.00x"
    for row in by_batch[1:] + by_obstacles[1:]:
        rate, micros = float(row[1].replace(",", "")), float(row[2])
        assert rate > 0 and micros == pytest.approx(1e6 / rate, rel=0.01, abs=0.01)


def _tables(text: str) -> list[list[list[str]]]:
    """The markdown tables of ``text`` in order, each as rows of cells (the header first, no separator)."""
    tables: list[list[list[str]]] = []
    previous = ""
    for line in text.splitlines():
        if line.startswith("| "):
            if not previous.startswith("|"):
                tables.append([])
            tables[-1].append([c.strip() for c in line.strip().strip("|").split("|")])
        previous = line
    return tables


def test_profile_prints_top_functions_of_training_and_evaluation(capsys, one_torch_thread):
    assert main(["profile", "--steps", "64", "--episodes", "4", "--top", "3", *one_torch_thread]) == 0
    out = capsys.readouterr().out
    assert "torch threads 1" in out
    _, train, evaluation = out.split("\n## ")
    steps = re.match(r"PPO training, ([\d,]+) env steps \(whole rollouts\) on the batched UAVNavVecEnv", train)
    assert steps and int(steps.group(1).replace(",", "")) >= 64
    assert evaluation.startswith("Evaluation, 4 episodes at 5 obstacles, batched 4:")
    for section, outermost in ((train, "(learn)`"), (evaluation, "(run_episodes)`")):
        assert re.findall(r"Top 3 by (.*) time:", section) == ["cumulative", "total (own)"]
        tables = _tables(section)
        assert len(tables) == 2
        for table, sort, column in zip(tables, ("cumtime", "tottime"), (3, 2)):
            assert table[0] == ["function", "calls", "tottime (s)", "cumtime (s)", f"{sort} share of total"]
            assert len(table) == 1 + 3  # the header and --top rows
            times = [float(r[column]) for r in table[1:]]
            assert times == sorted(times, reverse=True)
            assert all(re.fullmatch(r"\d+\.\d%", r[4]) for r in table[1:])
        assert tables[0][1][0].endswith(outermost)  # the profiled call itself has the most cumulative time


def test_time_to_target_reached_at_the_first_check(capsys, one_torch_thread):
    # A goal radius of 300 m makes the task easy enough that one rollout of training gives some successes
    # (about a third of 50 episodes); the target of 1% needs one.
    argv = ["time-to-target", "--target", "0.01", "--check-every", "64", "--episodes", "50", "--max-steps", "100000"]
    assert main([*argv, "--seeds", "0", *one_torch_thread, "world.goal_radius_m=300"]) == 0
    out = capsys.readouterr().out
    assert "the default recipe with world.goal_radius_m=300" in out
    assert "50 validation episodes (seeds 1,001,000 to 1,001,049)" in out  # held out: eval.seed + eval.episodes on
    rows = _sections("## t\n" + out)["t"]
    assert rows[0][:4] == ["seed", "reached at (env steps)", "training wall (s)", "total wall incl. evaluation (s)"]
    seed, steps, wall, total, completion, checks = rows[1]
    assert seed == "0" and checks == "1" and 0 < int(steps.replace(",", "")) < 100_000
    assert 0 < float(wall) <= float(total) and float(completion.rstrip("%")) >= 1
    assert re.search(r"median of 1 seed: \d+\.\d s of training to 1% completion", out)


def test_time_to_target_not_reached(capsys, one_torch_thread):
    argv = ["time-to-target", "--target", "1", "--check-every", "64", "--episodes", "10", "--max-steps", "64"]
    assert main([*argv, "--seeds", "0", "1", *one_torch_thread]) == 0
    out = capsys.readouterr().out
    rows = _sections("## t\n" + out)["t"][1:]
    assert [r[0] for r in rows] == ["0", "1"]
    for _, steps, wall, total, completion, checks in rows:
        assert re.fullmatch(r"not reached within [\d,]+", steps) and wall.startswith("> ") and total.startswith("> ")
        assert "(best " in completion and checks == "1"
    assert "median of 2 seeds: not reached within 64 env steps" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["scale", "--batch-sizes", "0"],
        ["scale", "--seconds", "0"],
        ["scale", "--obstacles", "-1"],
        ["scale", "--n-obstacles", "100000"],
        ["profile", "--top", "0"],
        ["profile", "--torch-threads", "0"],
        ["time-to-target", "--target", "0"],
        ["time-to-target", "--target", "1.5"],
        ["time-to-target", "--check-every", "0"],
        ["time-to-target", "--max-steps", "0"],
        ["time-to-target", "--seeds", "-1"],
        ["time-to-target", "--seeds", "100"],  # training seeds would reach the evaluation seeds
        ["time-to-target", "no_such_key=1"],
    ],
)
def test_bad_arguments_of_the_new_subcommands_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_protocol_evaluates_the_shipped_policy_as_it_was_measured(capsys):
    import json

    from uavexp.policies import paths

    assert main(["protocol", "eval.episodes=200"]) == 0
    out = capsys.readouterr().out
    for part in ("load the shipped policy", "evaluate (in this process)", "load + evaluate"):
        assert re.search(rf"\| {re.escape(part)} \| \d+\.\d\d \|", out)
    assert "uavexp-eval" not in out  # the command is timed only with --command
    # 3 x 200 episodes from seed 1000000: the completion measured on them when the policy was shipped (its
    # training run's own, recorded in default.json, is on the tuning worlds from 2000000).
    assert json.loads(paths()[2].read_text())["eval_seed"] == 2_000_000
    assert "the shipped policy, 600 episodes" in out
    assert "completion: 0 obstacles 97.0%, 5 obstacles 95.0%, 10 obstacles 96.0%" in out
    with pytest.raises(SystemExit) as e:
        main(["protocol", "eval.episodes=nope"])
    assert e.value.code == 2
