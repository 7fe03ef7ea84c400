# @package _global_
# The weights of the terms that matter in the recipe's reward (shaped_charge): the charge bonus and the
# progress shaping, 3 x 3 values, 3 training seeds each, at the recipe's budget, with the planner's
# charge decision. 27 runs, two at a time. Test worlds from eval.seed=3000000, as in reward_ablation.
#   uavexp-train -m +experiment=reward_weights
#   uavexp-report experiment=reward_weights out=experiments/results/reward_weights
defaults:
  - override /algo: ppo_tuned
  - override /reward: shaped_charge
  - override /hydra/launcher: joblib

eval:
  seed: 3000000
tracking:
  experiment: reward_weights
  description: >-
    Weight sweep of the recipe's reward (shaped_charge): reward.terms.charge x reward.terms.progress, 3 seeds
    each at the recipe's budget; the sweep run's description compares the settings.

hydra:
  launcher:
    n_jobs: 2
  sweeper:
    params:
      reward.terms.charge: 25.0,50.0,100.0
      reward.terms.progress: 0.05,0.1,0.2
      seed: 0,1,2
