# Written by uavexp-tune: study 'ppo', best trial 14 of 12, mean completion 0.901
# on seeds [50, 51], tuning worlds from eval.seed=2000000 (100 per family of train.worlds); MLflow run 34db995354b643bb966ca89d2083201d.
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
    net_arch:
    - 128
    - 128
