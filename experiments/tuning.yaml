# @package _global_
# One tuning protocol for every learned method (uavexp-tune --algo NAME, NAME one of conf/tune/*.yaml), in the
# map-free setting, on a mixture of the benchmark's eight world families (64 worlds, 8 of each, sensed alike):
# each trial trains tuning seeds 50 and 51 (training worlds 500,000+ and 510,000+) for the benchmark's budget
# (600k steps) and scores the mean completion over the families on 100 tuning worlds each from 2,000,000
# (the family's own obstacle count). The test worlds (1,000,000+ to 8,000,000+ of the studies) are never used.
# Every method gets the same budget: 16 trials, trial 0 the preset's own values (conf/algo/NAME.yaml; PPO's
# the recipe's ppo_tuned; SB3's defaults where a preset has none), then Optuna's TPE (sampler seed 0); the
# median pruner after a trial's first seed from the fifth trial on; two hidden layers of 128 for every network.
#   uavexp-tune --algo dqn --trials 16 --eval-episodes 100 --study dqn --storage sqlite:///outputs/tune/tuning.db \
#     --out outputs/tune/dqn +experiment=tuning train.torch_threads=1
# The best trial's algorithm is written as outputs/tune/<study>/algo/<algo>_tuned.yaml, committed as
# conf/algo/<algo>_tuned.yaml, and the study's table as experiments/results/tuning/<algo>/trials.csv.
defaults:
  - override /setting: map_free

algo:
  kwargs:
    policy_kwargs:
      net_arch: [128, 128]
train:
  timesteps: 600000
  n_envs: 64
  eval_freq: 0
  worlds: {urban5: 1, urban10: 1, grid_city: 1, dense30: 1, dynamic: 1, windy: 1, gusty: 1, multi_cs: 1}
eval:
  obstacles: [5]
  episodes: 100
  trajectories: 0
render:
  episodes: 0
tracking:
  experiment: tuning
  description: >-
    Tuning of the learned methods (uavexp-tune --algo NAME +experiment=tuning): map-free setting, a mixture of
    the eight benchmark families, tuning seeds 50 and 51, 600k steps per run, the mean completion over the
    families on 100 tuning worlds each from 2,000,000.
