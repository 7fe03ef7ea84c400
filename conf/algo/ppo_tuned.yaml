# PPO for this task on 2 CPU cores: 16 batched envs x 256 steps per rollout, 10 epochs of 256-sample
# minibatches (SB3's default update intensity per sample), gamma 0.99, no entropy bonus.
# Two hidden layers of 128 (SB3's default is 64): 95.9 / 89.5 / 86.2% vs 94.0 / 89.1 / 85.3% completion at
# 0 / 5 / 10 obstacles after 300k steps (one seed each; experiments/README.md).
name: ppo
kwargs:
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [128, 128]
