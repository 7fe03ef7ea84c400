# @package _global_
# The paper's inputs (map-free, conf/setting/map_free.yaml): the recipe with the reach charge decision, which reads only the UAV's and the
# target's positions and the battery, and the lookahead observation (what the UAV senses). Shipped as
# uavexp.load_policy("paper_inputs") (seed 0). 3 training seeds; the training runs' own evaluation is on the
# tuning worlds (2,000,000+, where the decision was taken); the test is run once per run on 5,000,000+.
#   uavexp-train -m +experiment=paper_inputs hydra/launcher=joblib hydra.launcher.n_jobs=2 train.torch_threads=1
#   uavexp-eval run=<each run id> eval.seed=5000000 tracking.experiment=paper_inputs      (the test, once)
#   uavexp-eval policy=oracle eval.seed=5000000 tracking.experiment=paper_inputs
defaults:
  - override /setting: map_free

eval:
  seed: 2000000
tracking:
  experiment: paper_inputs
  description: >-
    The paper's inputs, no map: the recipe with the reach charge decision (the battery and the UAV's and the
    target's positions) and the lookahead observation, 3 training seeds, validated on the tuning worlds
    (2,000,000+), tested once on worlds from 5,000,000 beside the oracle (which reads the map).

hydra:
  sweeper:
    params:
      seed: 0,1,2
