# @package _global_
# The benchmark beyond the paper: every method trained and tested on every world family, 3 training seeds,
# the same step budget (train.timesteps, 600k), hyperparameters as decided before any test (the recipe's PPO
# from uavexp-tune on the tuning worlds, also for MaskablePPO and RecurrentPPO; A2C and DQN with SB3's defaults).
# Tested once on 1000 worlds of the family itself, from a fresh test range (6,000,000+) that no decision has seen.
#   uavexp-train -m +experiment=benchmark hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-train -m +experiment=benchmark algo=a2c ...        (one method: override the sweep's algo list)
#   uavexp-eval -m +experiment=benchmark_baselines                        (the heuristic and the oracle)
#   uavexp-report experiment=benchmark out=experiments/results/benchmark
eval:
  obstacles: ["${world.n_obstacles}"]
  seed: 6000000
tracking:
  experiment: benchmark
  description: >-
    The benchmark beyond the paper: PPO (the recipe), A2C, DQN, MaskablePPO and RecurrentPPO trained on each world family (urban5, urban10, grid_city, dense30, dynamic, windy, gusty, multi_cs) with 3 seeds and the same 600k-step budget, the heuristic and the oracle beside them, each tested once on 1000 worlds of its family from seeds 6,000,000+.

hydra:
  sweeper:
    params:
      world: urban5,urban10,grid_city,dense30,dynamic,windy,gusty,multi_cs
      algo: ppo_tuned,a2c,dqn,maskable_ppo,recurrent_ppo
      seed: 0,1,2
