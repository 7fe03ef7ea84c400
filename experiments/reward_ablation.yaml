# @package _global_
# What each reward term is worth: the same PPO recipe trained with each reward variant, 3 seeds each.
#   uavexp-train -m +experiment=reward_ablation                       (sequential)
#   uavexp-train -m +experiment=reward_ablation hydra/launcher=joblib hydra.launcher.n_jobs=2
#   uavexp-report experiment=reward_ablation
defaults:
  - override /algo: ppo_tuned

train:
  timesteps: 300000
tracking:
  experiment: reward_ablation

hydra:
  sweeper:
    params:
      reward: paper,paper_bonus,distance_only,progress_only,shaped,shaped_safe,shaped_charge
      seed: 0,1,2
