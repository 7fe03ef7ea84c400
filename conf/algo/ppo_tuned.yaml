# PPO tuned for this task on 2 CPU cores: short rollouts over many envs, few epochs.
name: ppo
kwargs:
  n_steps: 128
  batch_size: 512
  n_epochs: 4
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.95
  ent_coef: 0.01
  clip_range: 0.2
  policy_kwargs:
    net_arch: [128, 128]
