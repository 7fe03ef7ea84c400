# @package _global_
# The recipe that beats the paper (the defaults of conf/config.yaml), 3 training seeds, with SPL.
#   uavexp-train -m +experiment=recipe hydra/launcher=joblib hydra.launcher.n_jobs=2
#   uavexp-report experiment=recipe out=experiments/results/recipe
eval:
  spl: true
tracking:
  experiment: recipe

hydra:
  sweeper:
    params:
      seed: 0,1,2
