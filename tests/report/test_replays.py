"""Episode replays: which episodes, flown again exactly, rendered as GIF and PNG and logged under replays/."""

from __future__ import annotations

import pandas as pd
import pytest
import torch
from mlflow.tracking import MlflowClient
from PIL import Image
from runner_helpers import artifact_paths, uri_of

from uavexp import api
from uavexp.agents import ClimbCruisePolicy
from uavexp.cli import compose
from uavexp.config import RenderConfig, to_typed
from uavexp.experiment.evaluate import evaluate
from uavexp.experiment.flights import fly, render_replays
from uavexp.report.replays import MAX_FRAMES, frame_steps, select_episodes

torch.set_num_threads(1)


def records(rows: dict[int, list[str]]) -> pd.DataFrame:
    """Records by hand: per obstacle count, outcomes of seeds 100, 101, ..."""
    return pd.DataFrame(
        [
            {"obstacles": n, "episode_seed": 100 + k, "outcome": o}
            for n, outcomes in rows.items()
            for k, o in enumerate(outcomes)
        ]
    )


def picked(recs: pd.DataFrame, k: int) -> dict[int, list[tuple[int, str]]]:
    sel = select_episodes(recs, k)
    return {int(n): list(zip(g["episode_seed"], g["outcome"])) for n, g in sel.groupby("obstacles")}


def test_selection_covers_every_failure_cause_that_occurred():
    recs = records(
        {
            0: ["success"] * 6,
            5: ["success", "success", "success", "low_battery", "success", "collision", "collision"],
            10: ["stuck", "collision", "low_battery", "collision", "success"],
        }
    )
    got = picked(recs, 2)
    assert got[0] == [(100, "success"), (101, "success")]  # no failure occurred: k successes
    assert {o for _, o in got[5]} == {"success", "low_battery", "collision"}  # k + causes at most
    assert got[5] == [(100, "success"), (103, "low_battery"), (105, "collision")]  # the first of each, seed order
    assert {o for _, o in got[10]} == {"success", "collision", "low_battery", "stuck"}
    assert len(got[10]) == 4
    # More than the causes: filled in seed order, alternating successes and failures.
    assert picked(recs, 5)[5] == [
        (100, "success"),
        (101, "success"),
        (103, "low_battery"),
        (105, "collision"),
        (106, "collision"),
    ]
    assert picked(recs, 0) == {} and picked(recs.iloc[0:0], 2) == {}


def test_selection_only_failures():
    assert picked(records({5: ["stuck", "stuck", "stuck"]}), 2) == {5: [(100, "stuck"), (101, "stuck")]}


def test_frames_are_subsampled_with_first_and_last():
    assert frame_steps(5).tolist() == [0, 1, 2, 3, 4, 5]
    steps = frame_steps(300)
    assert len(steps) == MAX_FRAMES and steps[0] == 0 and steps[-1] == 300


@pytest.fixture(scope="module")
def heuristic_eval():
    cfg = api.config([]).sim()
    policy = ClimbCruisePolicy(cfg)
    return policy, cfg, evaluate(policy, cfg, [0, 10], 6, 1_000_000)


def test_replays_match_the_records_and_render_valid_files(heuristic_eval, tmp_path):
    policy, cfg, recs = heuristic_eval
    for r in select_episodes(recs, 1).itertuples():  # flown alone, as in the batch
        f = fly(policy, cfg, int(r.obstacles), int(r.episode_seed))
        assert (f.outcome, f.steps) == (r.outcome, r.steps)
        assert len(f.path) == len(f.battery) == len(f.task_target) == r.steps + 1
        assert abs(float(abs(f.path[1:] - f.path[:-1]).sum()) - r.path_length_m) < 1e-6
        assert (f.path[-1] == f.sim.pos[0]).all()
    files = render_replays(policy, cfg, recs, 1, tmp_path / "replays")
    picks = select_episodes(recs, 1)
    assert len(files) == 2 * len(picks) >= 4
    names = {p.name for p in files}
    for r in picks.itertuples():
        stem = f"obstacles_{r.obstacles}-seed_{r.episode_seed}-{r.outcome}"
        assert {f"{stem}.gif", f"{stem}.png"} <= names
    for p in files:
        head = p.read_bytes()[:8]
        if p.suffix == ".gif":
            assert head.startswith(b"GIF8")
            with Image.open(p) as im:
                assert im.n_frames > 1
            assert p.stat().st_size < 1_500_000
        else:
            assert head == b"\x89PNG\r\n\x1a\n"
    assert render_replays(policy, cfg, recs, 0, tmp_path / "none") == []
    assert not (tmp_path / "none").exists()


def test_render_config_is_a_checked_group():
    assert to_typed(compose("config", [])).render.episodes == 2
    assert to_typed(compose("config", ["render=default", "render.episodes=0"])).render.episodes == 0
    with pytest.raises(ValueError, match=r"render\.episodes"):
        to_typed(compose("config", ["render.episodes=-1"]))
    for bad in (1.5, True, "2"):
        with pytest.raises(ValueError, match=r"render\.episodes"):
            RenderConfig(episodes=bad)


@pytest.mark.e2e
def test_eval_logs_replays_as_artifacts(tmp_path):
    uri = uri_of(tmp_path)
    common = [
        "policy=heuristic",
        "eval.episodes=3",
        "eval.obstacles=[0,5]",
        "eval.trajectories=0",
        f"tracking.uri={uri}",
    ]
    recs = api.evaluate([*common, "render.episodes=1"], out_dir=tmp_path / "run")
    arts = artifact_paths(MlflowClient(uri), recs.attrs["run_id"])
    gifs = sorted(a for a in arts if a.startswith("replays/") and a.endswith(".gif"))
    pngs = sorted(a for a in arts if a.startswith("replays/") and a.endswith(".png"))
    assert gifs and len(gifs) == len(pngs) == len(select_episodes(recs, 1))
    assert "replays/obstacles_0-seed_1000000-" + recs.iloc[0]["outcome"] + ".gif" in gifs
    none = api.evaluate([*common, "render.episodes=0"], out_dir=tmp_path / "none")
    assert not any(a.startswith("replays/") for a in artifact_paths(MlflowClient(uri), none.attrs["run_id"]))
