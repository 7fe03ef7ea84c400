"""Four parallel training jobs (the joblib launcher) writing to one store: a SQLite file, then a local `mlflow server`.

Every job must end FINISHED with all its metrics and artifacts, and each run's
artifacts must be its own (the seed in its stored config, metrics equal to its
breakdown table, the breakdown equal to its episode records).
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest
import yaml
from mlflow.tracking import MlflowClient
from runner_helpers import QUICK, TRAIN_ARTIFACTS, artifact_paths, run_cli, runs_of, uri_of

from uavexp.agents.learned import load_model

#: Every test here starts processes, servers or trainings: the fast tier leaves them out. One worker of
#: ``--dist loadgroup`` takes both, one after the other: sixteen jobs at once on one core took 1.7x as long.
#: Four jobs (the reliability issue's count) on two cores already write at once; tests/load.py runs 32.
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("four_jobs")]

SEEDS = tuple(range(4))
EPISODES = 4
OBSTACLES = (0, 5, 10)
TIMESTEPS = 512
SWEEP = [
    "-m",
    *QUICK,
    "train.n_envs=2",
    f"train.timesteps={TIMESTEPS}",
    "train.torch_threads=1",
    f"eval.episodes={EPISODES}",
    "eval.trajectories=0",
    "render.episodes=0",  # replays are not what these tests check; renders cost a quarter of the jobs' time
    f"seed={','.join(map(str, SEEDS))}",
    "hydra/launcher=joblib",
    f"hydra.launcher.n_jobs={len(SEEDS)}",
]
RATES = ("completion", "collision", "low_battery", "stuck")
OUTCOME_OF = {"completion": "success", "collision": "collision", "low_battery": "low_battery", "stuck": "stuck"}
EVAL_METRICS = {f"eval/obstacles_{n}/{r}_rate{s}" for n in OBSTACLES for r in RATES for s in ("", "_lo", "_hi")} | {
    f"eval/obstacles_{n}/mean_path_length_m" for n in OBSTACLES
}


def _most_at_once(runs: list) -> int:
    """The largest number of ``runs`` open at the same moment."""
    events = sorted([(r.info.start_time, 1) for r in runs] + [(r.info.end_time, -1) for r in runs])
    most = now = 0
    for _, step in events:
        now += step
        most = max(most, now)
    return most


def _check_sweep(uri: str, tmp: Path) -> list:
    """The sweep in store ``uri`` is complete: one parent, four FINISHED children, nothing lost or mixed up."""
    client = MlflowClient(uri)
    runs = runs_of(uri)
    parents = [r for r in runs if r.data.tags.get("uavexp.kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("uavexp.kind") == "train"]
    assert len(parents) == 1 and len(children) == len(SEEDS), [(r.info.run_name, r.info.status) for r in runs]
    assert {r.info.status for r in runs} == {"FINISHED"}, [(r.info.run_name, r.info.status) for r in runs]
    assert {c.data.tags["mlflow.parentRunId"] for c in children} == {parents[0].info.run_id}
    names = sorted(c.info.run_name for c in children)  # <algo>-<reward>-<world>-s<seed>
    prefix = names[0].rsplit("-s", 1)[0]
    assert names == [f"{prefix}-s{s}" for s in SEEDS], names
    assert len({c.info.run_id for c in children}) == len(SEEDS)
    # the jobs really ran side by side: in worker processes, several runs open at once
    assert len({c.data.tags["uavexp.pid"] for c in children}) >= 2
    assert _most_at_once(children) >= 2
    # the same metrics from every job (rollout/* only once an episode ended during training)
    metric_keys = {frozenset(k for k in c.data.metrics if not k.startswith("rollout/")) for c in children}
    assert len(metric_keys) == 1, "the jobs logged different metric sets"
    for c in children:
        run_id, seed = c.info.run_id, int(c.data.params["seed"])
        m = c.data.metrics
        assert m.keys() >= EVAL_METRICS | {"time/total_timesteps", "train/wall_time_s"}, sorted(EVAL_METRICS - set(m))
        assert m["time/total_timesteps"] >= TIMESTEPS
        assert c.data.params["train.torch_threads_used"] == "1"
        arts = artifact_paths(client, run_id)
        assert arts >= TRAIN_ARTIFACTS, sorted(TRAIN_ARTIFACTS - arts)
        got = {}
        for a in ("config.yaml", "eval/episodes.csv", "eval/breakdown.csv", "model/model.zip"):
            dst = tmp / "downloads" / run_id / a.replace("/", "_")
            dst.mkdir(parents=True)
            got[a] = Path(client.download_artifacts(run_id, a, str(dst)))
        assert yaml.safe_load(got["config.yaml"].read_text())["seed"] == seed  # its own config, not a neighbour's
        records = pd.read_csv(got["eval/episodes.csv"])
        breakdown = pd.read_csv(got["eval/breakdown.csv"]).set_index("obstacles")
        assert len(records) == EPISODES * len(OBSTACLES) and set(records["obstacles"]) == set(OBSTACLES)
        for n in OBSTACLES:
            outcomes = records.loc[records["obstacles"] == n, "outcome"]
            assert breakdown.loc[n, "episodes"] == EPISODES
            for r in RATES:
                from_records = float((outcomes == OUTCOME_OF[r]).mean())
                assert math.isclose(breakdown.loc[n, f"{r}_rate"], from_records), (run_id, n, r)
                assert math.isclose(m[f"eval/obstacles_{n}/{r}_rate"], from_records), (run_id, n, r)
        assert load_model(got["model/model.zip"]).num_timesteps >= TIMESTEPS
    return children


@pytest.mark.slow
def test_four_parallel_jobs_on_one_sqlite_store(tmp_path):
    uri = uri_of(tmp_path, fresh=True)  # four jobs at once on a new file: its tables are made once
    proc = run_cli("uavexp-train", [*SWEEP, f"tracking.uri={uri}"], tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    children = _check_sweep(uri, tmp_path)
    # artifacts beside the SQLite file, where the store says they are
    assert all(c.info.artifact_uri.startswith((tmp_path / "mlartifacts").as_uri()) for c in children)


@pytest.mark.slow
def test_four_parallel_jobs_on_a_local_mlflow_server(tmp_path, mlflow_server):
    url, backend = mlflow_server
    work = tmp_path / "work"
    work.mkdir()
    proc = run_cli("uavexp-train", [*SWEEP, f"tracking.uri={url}"], work, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:] + (tmp_path / "server.log").read_text()[-2000:]
    children = _check_sweep(url, work)
    # everything went through the server: its database holds the runs, its artifact store the files
    assert {r.info.run_id for r in runs_of(backend)} >= {c.info.run_id for c in children}
    assert all(c.info.artifact_uri.startswith("mlflow-artifacts:") for c in children)
    stored = [p.as_posix() for p in (tmp_path / "server-artifacts").rglob("*")]
    for c in children:
        assert any(p.endswith(f"{c.info.run_id}/artifacts/model/model.zip") for p in stored), c.info.run_id
