# @package _global_
# The shipped default policy, uavexp.load_policy(): the recipe (conf/config.yaml) in the map-aware setting
# (conf/setting/map_aware.yaml): the guided observation, whose per-move block says which moves follow a shortest
# lattice path to the current goal, and the planner's charge decision. It reads the map twice: for the charge decision (the planner) and for its moves. 3 training seeds; the training runs' own
# evaluation is on the tuning worlds (2,000,000+, where the decision to ship it was taken); the test is run once
# per run on a range no decision has seen.
#   uavexp-train -m +experiment=map_aware hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-eval run=<each run id> eval.seed=7000000 tracking.experiment=map_aware       (the test, once)
#   uavexp-eval policy=oracle eval.seed=7000000 tracking.experiment=map_aware
defaults:
  - override /setting: map_aware

eval:
  seed: 2000000
render:
  episodes: 0
tracking:
  experiment: map_aware
  description: >-
    The map-aware setting: the recipe with the guided observation (per move, whether it follows a shortest path
    to the current goal, from the map) and the planner's charge decision, 3 training seeds, validated on the
    tuning worlds (2,000,000+), tested once on worlds from 7,000,000, beside the recipe, the heuristic and the
    oracle on the same worlds.

hydra:
  sweeper:
    params:
      seed: 0,1,2
