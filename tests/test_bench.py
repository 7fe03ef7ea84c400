"""The benchmark commands run and print what they measured (no timing is asserted)."""

from __future__ import annotations

import re

import pytest

from uavexp.bench import main


def test_env_benchmark_prints_a_row_per_obstacle_count(capsys):
    assert main(["env", "--obstacles", "0", "3", "--num-envs", "4", "--seconds", "0.05", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if re.match(r"\| \d+ \|", line)]
    assert [r.split("|")[1].strip() for r in rows] == ["0", "3"]
    assert all(r.rstrip(" |").endswith("x") for r in rows)


def test_eval_benchmark_compares_one_at_a_time_with_batched(capsys):
    assert main(["eval", "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert "| one at a time |" in out and "| batched (500) |" in out and "batched / one at a time:" in out


def test_train_benchmark_compares_dummy_with_batched(capsys):
    assert main(["train", "--steps", "64"]) == 0
    out = capsys.readouterr().out
    assert "DummyVecEnv of 16 single envs" in out and "batched UAVNavVecEnv of 16" in out
    assert re.search(r"batched / DummyVecEnv: \d+\.\d\dx", out)


@pytest.mark.parametrize("argv", [["env", "--num-envs", "0"], ["eval", "--episodes", "0"], ["train", "--steps", "0"]])
def test_bad_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
