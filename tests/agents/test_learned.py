"""Loading models: clear errors before evaluation for missing, corrupt, truncated or mismatched zips."""

from __future__ import annotations

import pytest
from runner_helpers import run_cli, uri_of

from uavexp.agents.learned import load_model, make_model
from uavexp.config import AlgoConfig
from uavexp.envs.sb3 import UAVNavVecEnv


@pytest.fixture(scope="module")
def model_zip(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "model.zip"
    make_model(AlgoConfig(name="ppo", kwargs={"n_steps": 64}), UAVNavVecEnv(2, observation="extended"), seed=0).save(
        path
    )
    return path


def test_a_good_model_loads_and_predicts(model_zip):
    env = UAVNavVecEnv(2, observation="extended")
    model = load_model(model_zip, env=env, algo="ppo")
    env.seed(0)
    action, _ = model.predict(env.reset(), deterministic=True)
    assert action.shape == (2,)


def test_missing_corrupt_and_truncated_zips_are_value_errors(model_zip, tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_model(tmp_path / "absent.zip")
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"not a zip at all" * 100)
    with pytest.raises(ValueError, match="not a readable SB3 zip"):
        load_model(garbage)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(model_zip.read_bytes()[: model_zip.stat().st_size // 2])
    with pytest.raises(ValueError, match="invalid model="):
        load_model(truncated)


def test_a_model_for_another_observation_space_is_refused(model_zip):
    with pytest.raises(ValueError, match=r"shape \(28,\).*\(25,\)"):
        load_model(model_zip, env=UAVNavVecEnv(2), algo="ppo")
    with pytest.raises(ValueError, match=r"shape \(28,\).*\(25,\)"):
        load_model(model_zip, observation_space=UAVNavVecEnv(1).observation_space)


def test_eval_of_a_corrupt_model_exits_2_with_one_line_and_no_run(tmp_path):
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"\x00" * 1000)
    proc = run_cli("uavexp-eval", [f"model={bad}", f"tracking.uri={uri_of(tmp_path)}"], tmp_path)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "invalid model=" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()


def test_eval_of_a_model_for_another_observation_refuses_before_running(model_zip, tmp_path):
    args = [f"model={model_zip}", "world.observation=default", f"tracking.uri={uri_of(tmp_path)}"]
    proc = run_cli("uavexp-eval", args, tmp_path)
    assert proc.returncode == 2 and "(28,)" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()
