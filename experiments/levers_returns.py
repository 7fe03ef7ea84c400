"""What the training objective prefers: each finished run of the levers study on one family, and the heuristic,
flown on that family's tuning worlds (the study's evaluation worlds, seeds from 2,000,000), with the mean
discounted return of the training reward (PPO's gamma) beside the completion rate.

A policy whose discounted return is above the heuristic's while it completes fewer episodes is doing what its
objective asks: the objective, not the optimiser, ranks them so.

    python experiments/levers_returns.py sqlite:///outputs/levers/mlflow.db grid_city [--episodes 300]
"""

from __future__ import annotations

import argparse
import tempfile
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from uavexp import api, tracking
from uavexp.agents import ClimbCruisePolicy
from uavexp.agents.learned import load_model
from uavexp.sim.config import SimConfig
from uavexp.sim.core import SUCCESS, BatchSim


def fly(policy: Any, cfg: SimConfig, seeds: list[int], gamma: float) -> tuple[float, float]:
    """Mean discounted return (training reward, ``gamma``) and completion of ``policy`` (SB3's ``predict``,
    deterministic) on the worlds ``seeds``."""
    n = len(seeds)
    sim = BatchSim(cfg, n)
    obs = sim.reset_worlds(range(n), rngs=[seeding.np_random(s)[0] for s in seeds])
    ret, disc, done, success = np.zeros(n), np.ones(n), np.zeros(n, bool), np.zeros(n, bool)
    while not done.all():
        result = sim.step(
            np.where(done, 6, policy.predict(obs, deterministic=True)[0])
        )  # ended worlds hover; their rewards are not counted
        ret += np.where(done, 0.0, disc * result.reward)
        disc *= gamma
        end = (result.terminated | result.truncated) & ~done
        success |= end & (result.outcome == SUCCESS)
        done |= end
        obs = result.obs
    return float(ret.mean()), float(success.mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("uri", help="the levers study's MLflow store")
    parser.add_argument("world", help="the family (world preset)")
    parser.add_argument("--episodes", type=int, default=300)
    args = parser.parse_args()
    base = api.config(["+experiment=levers", f"world={args.world}"])
    seeds = list(range(base.eval.seed, base.eval.seed + args.episodes))
    client = tracking.connect(args.uri)
    runs = tracking.search_runs(client, "levers", "attributes.status = 'FINISHED'")
    print(f"{args.world}, worlds {seeds[0]:,}-{seeds[-1]:,}: each run's mean discounted return of its training")
    print("reward at its gamma and its completion, beside the heuristic's under the same objective")
    heuristic: dict[str, tuple[float, float]] = {}  # the objective (reward and gamma) -> the heuristic's
    for run in runs:
        overrides = run.tags.get("uavexp.overrides", "").split()
        if run.tags.get("uavexp.kind") != "train" or run.tags.get("uavexp.choice.world") != args.world:
            continue
        keep = [o for o in overrides if o.split("=")[0].lstrip("+") not in ("tracking.uri", "train.torch_threads")]
        cfg = api.config(keep)
        gamma = cfg.algo.kwargs["gamma"]
        objective = f"{cfg.sim().reward}, gamma={gamma}"
        if objective not in heuristic:
            heuristic[objective] = fly(ClimbCruisePolicy(cfg.sim()), cfg.sim(), seeds, gamma)
        with tempfile.TemporaryDirectory() as tmp:
            model = load_model(str(tracking.download(client, run.run_id, "model/model.zip", tmp)))
        ret, done = fly(model, cfg.sim(), seeds, gamma)
        h_ret, h_done = heuristic[objective]
        levers = " ".join(o for o in keep if not o.startswith(("seed=", "+experiment=", "world=")))
        print(
            f"  {run.name} [{levers}]: return {ret:.1f}, {100 * done:.1f} %"
            f" | heuristic: return {h_ret:.1f}, {100 * h_done:.1f} %"
        )


if __name__ == "__main__":
    main()
