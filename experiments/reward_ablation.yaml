# @package _global_
# What each reward term is worth, at full strength: the recipe (conf/config.yaml) trained with each reward
# preset of conf/reward, 3 training seeds each, at the recipe's budget (600k steps), in two information
# settings of the charge decision: the planner's (reads the map, the recipe's) and eq. (9)'s (the paper's:
# battery, distances, line of sight). 7 x 3 x 2 = 42 runs, two at a time (joblib).
# Test worlds from eval.seed=3000000, a range no decision of the recipe or of this study used; validation
# worlds (the learning curves) follow them.
#   uavexp-train -m +experiment=reward_ablation
#   uavexp-report experiment=reward_ablation out=experiments/results/reward_ablation
defaults:
  - override /algo: ppo_tuned
  - override /hydra/launcher: joblib

eval:
  seed: 3000000
tracking:
  experiment: reward_ablation
  description: >-
    What each reward term is worth: the recipe trained with each reward preset of conf/reward, 3 seeds at
    the recipe's budget, with the planner's and with the paper's charge decision (selector); the sweep
    run's description compares the variants (table, rliable's aggregate statistics, learning curves).

hydra:
  launcher:
    n_jobs: 2
  sweeper:
    params:
      selector: planner,paper
      reward: paper,paper_bonus,distance_only,progress_only,shaped,shaped_safe,shaped_charge
      seed: 0,1,2
