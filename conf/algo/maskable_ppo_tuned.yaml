# MaskablePPO tuned by the one protocol of every learned method (experiments/tuning.yaml; the map-free setting,
# the eight benchmark families mixed, tuning seeds 50 and 51, 600k steps, 100 tuning worlds per family from
# 2,000,000): best of 16 trials (6 complete, 10 pruned) with a mean completion of 92.2 % over the families,
# against 90.9 % for trial 0, the recipe's PPO values (conf/algo/maskable_ppo.yaml).
# The study's table: experiments/results/tuning/maskable_ppo/trials.csv.
#   uavexp-tune --algo maskable_ppo --trials 16 --eval-episodes 100 --study maskable_ppo +experiment=tuning train.torch_threads=1
name: maskable_ppo
policy: MlpPolicy
kwargs:
  n_steps: 128
  batch_size: 1024
  n_epochs: 8
  learning_rate: 0.0003838523837767037
  gamma: 0.995
  gae_lambda: 0.95
  ent_coef: 0.003847778162483129
  clip_range: 0.3
  policy_kwargs:
    net_arch:
    - 128
    - 128
