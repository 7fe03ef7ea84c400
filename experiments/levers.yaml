# @package _global_
# Issue 27's levers, each measured on one family's tuning worlds before any test: the map-free setting (no
# map), PPO with the tuning protocol's values (ppo_protocol, "PPO (tuned)" of the benchmark), 600k steps,
# 3 training seeds (0-2; training worlds s*10000 + i), evaluated deterministically on 300 worlds of the
# family from seed 2,000,000 (2,000,000-2,000,299); no test world. The sweep compares the observation
# without and with the memory of the UAV's own track (world.observation=memory, docs/model.md); another
# lever is another value on the command line (e.g. world=dense30, algo=a2c_tuned).
#   uavexp-train -m +experiment=levers hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-report experiment=levers
defaults:
  - override /setting: map_free
  - override /algo: ppo_protocol
  - override /world: grid_city

train:
  timesteps: 600000
eval:
  obstacles: ["${world.n_obstacles}"]
  episodes: 300
  seed: 2000000
  trajectories: 0
render:
  episodes: 0
tracking:
  experiment: levers
  description: >-
    Issue 27's levers on a family's tuning worlds (2,000,000-2,000,299), map-free, PPO (ppo_protocol), 600k
    steps, 3 training seeds: the lookahead observation against the memory of the UAV's own track.

hydra:
  sweeper:
    params:
      world.observation: lookahead,memory
      seed: 0,1,2
