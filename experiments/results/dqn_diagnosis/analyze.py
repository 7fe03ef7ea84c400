"""Tuned DQN's diagnosis (README.md here): completion per training seed, and how its failing episodes end.

    python experiments/results/dqn_diagnosis/analyze.py sqlite:///outputs/diagnosis/mlflow.db [BAD_RUN GOOD_RUN]

Prints one row per finished training run of MLflow experiment ``dqn_diagnosis`` (seed, training worlds,
completion and low battery on urban5's tuning worlds) into ``runs.csv`` beside this file, and, given two run
ids, flies each run's model on the same 200 tuning worlds (2,000,000+) and prints where its low-battery
episodes end: the distance to the target, the share of moves that undo the previous one, and the share of
steps within 100 m of the target.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from uavexp import api, tracking
from uavexp.agents.learned import load_model
from uavexp.experiment.evaluate import fly_episodes

HERE = Path(__file__).resolve().parent
WORLDS = range(2_000_000, 2_000_200)


def runs_table(client: tracking.Client) -> pd.DataFrame:
    rows = []
    for r in tracking.search_runs(client, "dqn_diagnosis", "attributes.status = 'FINISHED'"):
        if r.tags.get("uavexp.kind") != "train":
            continue
        overrides = r.tags.get("uavexp.overrides", "")
        rows.append(
            {
                "run_id": r.run_id,
                "seed": int(r.params["seed"]),
                "training worlds": "mixture of 8" if "train.worlds" in overrides else "urban5",
                "completion": r.metrics["eval/obstacles_5/completion_rate"],
                "low_battery": r.metrics["eval/obstacles_5/low_battery_rate"],
                "collision": r.metrics["eval/obstacles_5/collision_rate"],
                "overrides": overrides,
            }
        )
    return pd.DataFrame(rows).sort_values(["training worlds", "seed", "overrides"]).reset_index(drop=True)


def reversing(path: np.ndarray) -> float:
    """The share of an episode's moves that undo the previous one (opposite displacements)."""
    d = np.diff(path, axis=0)
    n = np.linalg.norm(d, axis=1)
    d = d[n > 1e-6] / n[n > 1e-6, None]
    return float((np.sum(d[1:] * d[:-1], axis=1) < -0.99).mean()) if len(d) > 1 else 0.0


def endings(client: tracking.Client, run_id: str) -> str:
    cfg = api.config(["+experiment=dqn_diagnosis"]).sim()
    with tempfile.TemporaryDirectory() as tmp:
        model = load_model(tracking.download(client, run_id, "model/model.zip", tmp), algo="dqn", inference=True)
    flights = fly_episodes(model, cfg, 5, list(WORLDS))
    lines = [f"run {run_id}: {sum(f.outcome == 'success' for f in flights)} of {len(flights)} episodes completed"]
    for outcome in ("low_battery", "success"):
        fs = [f for f in flights if f.outcome == outcome]
        if fs:
            to_target = [np.linalg.norm(f.path - f.sim.target[0], axis=1) for f in fs]
            end = np.median([d[-1] for d in to_target])
            lines.append(
                f"  {outcome} ({len(fs)}): median end distance to the target {end:.0f} m, "
                f"moves undoing the previous one {np.mean([reversing(f.path) for f in fs]):.0%}, "
                f"steps within 100 m of the target {np.mean([(d < 100).mean() for d in to_target]):.0%}"
            )
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    client = tracking.connect(argv[0])
    table = runs_table(client)
    table.to_csv(HERE / "runs.csv", index=False)
    print("| seed | training worlds | completion % | low battery % | collision % |\n|---:|---|---:|---:|---:|")
    for r in table.itertuples():
        cells = [r.seed, r._3, f"{100 * r.completion:.1f}", f"{100 * r.low_battery:.1f}", f"{100 * r.collision:.1f}"]
        print("| " + " | ".join(map(str, cells)) + " |")
    for run_id in argv[1:]:
        print(endings(client, run_id))


if __name__ == "__main__":
    main(sys.argv[1:])
