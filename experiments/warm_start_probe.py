"""The warm start's probe on grid_city's tuning worlds, map-free (experiments/results/warm_start/README.md).

Prints the completion of the climb-and-cruise heuristic and of a policy cloned from it (no RL after the
cloning) on 300 tuning worlds from 2,000,000, and the mean episode return under the training reward,
undiscounted and discounted, of the heuristic, the clone and any trained models given, on 256 of them::

    python experiments/warm_start_probe.py [MODEL.zip ...]
"""

from __future__ import annotations

import sys

import numpy as np
import torch as th

from uavexp import api
from uavexp.agents import ClimbCruisePolicy
from uavexp.agents.imitation import imitate
from uavexp.agents.learned import load_model
from uavexp.envs.sb3 import UAVNavVecEnv
from uavexp.experiment.evaluate import evaluate
from uavexp.experiment.train import make_train_env, new_model, warm_start_steps

SEED = 2_000_000  # the tuning worlds


def returns(policy, cfg, deterministic: bool, n: int = 256, gammas=(0.98, 0.99, 0.999)) -> dict[str, float]:
    """Mean return of ``n`` episodes (worlds SEED + i), undiscounted and discounted, and their success rate."""
    env = UAVNavVecEnv(n, config=cfg.sim())
    env.seed(SEED)
    obs = env.reset()
    total, disc = np.zeros(n), {g: np.zeros(n) for g in gammas}
    alive, success, t = np.ones(n, bool), np.zeros(n, bool), 0
    while alive.any():
        actions, _ = policy.predict(obs, deterministic=deterministic)
        obs, rewards, dones, infos = env.step(np.asarray(actions))
        total += rewards * alive
        for g in gammas:
            disc[g] += g**t * rewards * alive
        t += 1
        for i in np.flatnonzero(dones & alive):
            success[i], alive[i] = infos[i]["outcome"] == "success", False
    return {"return": total.mean(), **{f"gamma {g}": v.mean() for g, v in disc.items()}, "success": success.mean()}


def main(models: list[str]) -> None:
    th.set_num_threads(1)
    cfg = api.config(["setting=map_free", "world=grid_city", "algo=ppo_tuned", "train.warm_start=heuristic"])
    heuristic = ClimbCruisePolicy(cfg.sim())
    env = make_train_env(cfg)
    clone = new_model(cfg, env)
    stats = imitate(clone, env, heuristic, warm_start_steps(cfg), epochs=cfg.train.warm_start_epochs, seed=cfg.seed)
    print("cloning:", {k: round(v, 3) for k, v in stats.items()})
    n = cfg.world.n_obstacles
    for name, policy in (("heuristic", heuristic), ("clone", clone)):
        df = evaluate(policy, cfg.sim(), [n], 300, SEED)
        print(f"{name}: completion {100 * (df.outcome == 'success').mean():.1f} % on 300 worlds from {SEED:,}")
    policies = [("heuristic", heuristic), ("clone", clone)]
    policies += [(path, load_model(path, inference=True)) for path in models]
    for name, policy in policies:
        for deterministic in (True, False) if name != "heuristic" else (True,):
            r = returns(policy, cfg, deterministic)
            mode = "deterministic" if deterministic else "sampling"
            print(
                f"{name} ({mode}):",
                ", ".join(f"{k} {v:.3f}" if k == "success" else f"{k} {v:.1f}" for k, v in r.items()),
            )


if __name__ == "__main__":
    main(sys.argv[1:])
