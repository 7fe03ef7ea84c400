# @package _global_
# The benchmark beyond the paper: every method trained and tested on every world family, in both information
# settings (conf/setting: map_free, the paper's inputs; map_aware, the shipped default's), 3 training seeds,
# the same step budget (train.timesteps, 600k). Every learned method runs with the best trial of its study
# under the one tuning protocol (experiments/tuning.yaml, on tuning worlds only: conf/algo/<algo>_tuned.yaml,
# PPO's conf/algo/ppo_protocol.yaml), the same values in both settings and on every family; PPO (recipe),
# the main job's values, runs beside them as a reference. Tested once on 1000 worlds of the family itself,
# from the test range 8,000,000+, which no decision has seen (6,000,000+ was the earlier benchmark's, read
# before the tuning and the space-time oracle; a run tested there is re-tested on 8,000,000+ on its own
# family, whose obstacle count the experiment's eval.obstacles takes, e.g. for an urban10 run
# `uavexp-eval run=ID world=urban10 +experiment=benchmark`; the report counts it as that run's result).
#   uavexp-train -m +experiment=benchmark hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-train -m +experiment=benchmark setting=map_free algo=a2c_tuned ...   (a part: override a sweep list)
#   uavexp-eval -m +experiment=benchmark_baselines                        (the heuristic and the oracle)
#   uavexp-report experiment=benchmark out=experiments/results/benchmark
eval:
  obstacles: ["${world.n_obstacles}"]
  seed: 8000000
tracking:
  experiment: benchmark
  description: >-
    The benchmark beyond the paper, in the map-free and the map-aware setting: PPO, A2C, DQN, MaskablePPO and
    RecurrentPPO with their tuned values (and PPO with the recipe's) trained on each world family (urban5,
    urban10, grid_city, dense30, dynamic, windy, gusty, multi_cs) with 3 seeds and the same 600k-step budget,
    the heuristic and the oracle beside them, each tested once on 1000 worlds of its family from seeds
    8,000,000+.

hydra:
  sweeper:
    params:
      setting: map_free,map_aware
      world: urban5,urban10,grid_city,dense30,dynamic,windy,gusty,multi_cs
      algo: ppo_protocol,a2c_tuned,dqn_tuned,maskable_ppo_tuned,recurrent_ppo_tuned,ppo_tuned
      seed: 0,1,2
