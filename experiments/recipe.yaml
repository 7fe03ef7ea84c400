# @package _global_
# The recipe that beats the paper (the defaults of conf/config.yaml), 3 training seeds, with SPL.
#   uavexp-train -m +experiment=recipe hydra/launcher=joblib hydra.launcher.n_jobs=2
#   uavexp-report experiment=recipe out=experiments/results/recipe
eval:
  spl: true
tracking:
  experiment: recipe
  description: >-
    The project's recipe (the defaults of conf/config.yaml: PPO tuned for the task, shaped reward with a charge bonus, the planner's charge decision, the lookahead observation) over 3 training seeds, tested on 1000 worlds each of 0, 5 and 10 obstacles, with SPL.

hydra:
  sweeper:
    params:
      seed: 0,1,2
