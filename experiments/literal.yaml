# @package _global_
# The literal paper on a fresh test range: paper_table2 (SB3's default PPO, eq. 10 as the reward, eq. 9 as the
# charge decision, the default observation, 500k steps on 5-obstacle worlds) with 3 training seeds, tested on
# worlds from 7,000,000 (the map-aware table's worlds). No decision was taken: the settings are the paper's.
#   uavexp-train -m +experiment=literal hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-report experiment=literal out=experiments/results/literal
defaults:
  - paper_table2

eval:
  seed: 7000000
render:
  episodes: 0
tracking:
  experiment: literal
  description: >-
    The literal paper (SB3's default PPO, eq. 10, eq. 9, the default observation) with 3 training seeds, tested
    once on worlds from 7,000,000.

hydra:
  sweeper:
    params:
      seed: 0,1,2
