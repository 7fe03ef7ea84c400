# PPO as the tuning protocol chose it (experiments/tuning.yaml, experiments/results/tuning/ppo/): the best of
# 16 trials, trial 14, 90.1 % mean completion over the eight families on the tuning worlds (2,000,000+, tuning
# seeds 50 and 51) against 88.1 % for trial 0, the recipe's conf/algo/ppo_tuned.yaml. Every learned method of
# the benchmark runs with its study's best trial; the recipe's values stay those of the main job and of every
# other study (ppo_tuned), and the benchmark reports both (PPO (tuned) and PPO (recipe)).
name: ppo
policy: MlpPolicy
kwargs:
  n_steps: 64
  batch_size: 128
  n_epochs: 10
  learning_rate: 0.0007011890542217696
  gamma: 0.98
  gae_lambda: 0.98
  ent_coef: 0.00944770687186807
  clip_range: 0.1
  policy_kwargs:
    net_arch: [128, 128]
