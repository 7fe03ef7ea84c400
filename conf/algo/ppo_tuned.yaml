# PPO for this task on 2 CPU cores, with train.n_envs=64 (conf/train/default.yaml): 64 batched envs x 64
# steps per rollout (4,096 samples), 10 epochs of 512-sample minibatches, gamma 0.99, no entropy bonus.
# Chosen by measurement (BENCHMARKS.md, 2026-12-14): over the earlier 16 x 256 steps with 256-sample
# minibatches, the median time to 90% completion at 5 obstacles fell from 56.6 to 44.8 s (seeds 0-2:
# 44.8 / 50.4 / 38.8 s against 207.5 / 56.6 / 53.3 s), and the completion after the 600k-step budget
# stayed as good: 93.7% against 93.6% mean over 0 / 5 / 10 obstacles and seeds 0-2 (1000 episodes each).
# Two hidden layers of 128 (SB3's default is 64): 95.9 / 89.5 / 86.2% vs 94.0 / 89.1 / 85.3% completion at
# 0 / 5 / 10 obstacles after 300k steps (one seed each, with the earlier rollout; experiments/README.md).
name: ppo
kwargs:
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [128, 128]
