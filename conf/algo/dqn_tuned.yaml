# DQN tuned by the one protocol of every learned method (experiments/tuning.yaml; the map-free setting, the
# eight benchmark families mixed, tuning seeds 50 and 51, 600k steps, 100 tuning worlds per family from
# 2,000,000): best of 16 trials (8 complete, 8 pruned) with a mean completion of 84.9 % over the families,
# against 10.6 % for trial 0, the earlier preset (conf/algo/dqn.yaml: SB3's defaults, a 100k buffer). Why the
# defaults failed: one gradient step of 32 samples per 4 vector steps of 64 worlds replays each transition
# 0.125 times; these values replay it 2 times (4 steps of 128), at about twice the wall time of a run (their
# trials took 6.1 min against 2.8 min for trial 0, two seeds each, three studies sharing the two cores).
# The study's table: experiments/results/tuning/dqn/trials.csv.
#   uavexp-tune --algo dqn --trials 16 --eval-episodes 100 --study dqn +experiment=tuning train.torch_threads=1
name: dqn
policy: MlpPolicy
kwargs:
  buffer_size: 300000
  learning_starts: 10000
  policy_kwargs:
    net_arch:
    - 128
    - 128
  learning_rate: 0.0002558896976312424
  batch_size: 128
  gamma: 0.99
  train_freq: 4
  gradient_steps: 4
  target_update_interval: 20000
  exploration_fraction: 0.20079482161771106
  exploration_final_eps: 0.039718810162893775
