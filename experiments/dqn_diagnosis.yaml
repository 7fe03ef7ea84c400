# @package _global_
# Why tuned DQN trails on the benchmark's urban5 (57-68 % on test worlds, 3 seeds) while its tuning trial
# reached 92-95 % on urban5's tuning worlds: the same values trained on urban5 alone and on the tuning's
# mixture of the eight families, each evaluated on urban5's tuning worlds (2,000,000+, 200 episodes), 3 tuning
# seeds (50-52); no test world. The benchmark's setting and budget (map-free, 600k steps).
#   uavexp-train -m +experiment=dqn_diagnosis                                   (urban5 alone)
#   uavexp-train -m +experiment=dqn_diagnosis '+train.worlds={urban5:1,urban10:1,grid_city:1,dense30:1,dynamic:1,windy:1,gusty:1,multi_cs:1}'
defaults:
  - override /setting: map_free
  - override /algo: dqn_tuned

world:
  n_obstacles: 5
train:
  timesteps: 600000
  n_envs: 64
  eval_freq: 100000
  eval_episodes: 100
eval:
  obstacles: [5]
  episodes: 200
  seed: 2000000
  trajectories: 0
render:
  episodes: 0
tracking:
  experiment: dqn_diagnosis
  description: >-
    Tuned DQN trained on urban5 alone against the tuning's mixture of eight families, evaluated on urban5's
    tuning worlds (2,000,000+), seeds 50-52.

hydra:
  sweeper:
    params:
      seed: 50,51,52
