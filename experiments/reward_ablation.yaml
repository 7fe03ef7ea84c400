# @package _global_
# What each reward term is worth: the recipe (conf/config.yaml) trained with each reward variant, 2 seeds
# each, at a third of the recipe's budget (200k steps) so that the 14 runs fit in half an hour on 2 cores.
#   uavexp-train -m +experiment=reward_ablation                       (sequential)
#   uavexp-train -m +experiment=reward_ablation hydra/launcher=joblib hydra.launcher.n_jobs=2
#   uavexp-report experiment=reward_ablation
defaults:
  - override /algo: ppo_tuned

train:
  timesteps: 200000
tracking:
  experiment: reward_ablation
  description: >-
    What each reward term is worth: the recipe trained with each reward preset of conf/reward, everything else fixed; the sweep run's description compares the variants.

hydra:
  sweeper:
    params:
      reward: paper,paper_bonus,distance_only,progress_only,shaped,shaped_safe,shaped_charge
      seed: 0,1
