"""``uavexp-demo``: fly one episode with the climb-and-cruise baseline and save the top view.

Example:
    uavexp-demo --obstacles 10 --seed 3 --out outputs/demo.png
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import cast

import gymnasium as gym
import numpy as np

import uavexp  # noqa: F401
from uavexp.agents.heuristic import ClimbCruisePolicy
from uavexp.envs import ENV_ID


def run_episode(n_obstacles: int, seed: int, out: Path) -> dict:
    """One episode; writes the final top view (with the path) to ``out``; returns the last info."""
    import matplotlib.image

    env = gym.make(ENV_ID, n_obstacles=n_obstacles, render_mode="rgb_array")
    policy = ClimbCruisePolicy.for_env(env)
    obs, info = env.reset(seed=seed)
    done = False
    steps = 0
    while not done:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(int(action))
        done = terminated or truncated
        steps += 1
    out.parent.mkdir(parents=True, exist_ok=True)
    # gymnasium types render() as any render mode's frames; rgb_array's is one (H, W, 3) array.
    matplotlib.image.imsave(out, cast(np.ndarray, env.render()))
    env.close()
    return {**info, "steps": steps}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="uavexp-demo", description=__doc__.splitlines()[0])
    parser.add_argument("--obstacles", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("outputs/demo.png"))
    args = parser.parse_args(argv)
    if args.obstacles < 0:
        parser.error(f"--obstacles={args.obstacles}: must be >= 0")
    info = run_episode(args.obstacles, args.seed, args.out)
    print(
        f"outcome={info['outcome']} steps={info['steps']} distance={info['distance_m']:.0f} m "
        f"energy={info['energy_used_j'] / 1000:.1f} kJ charges={info['charges']} battery={info['battery']:.0%}"
    )
    print(f"top view written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
