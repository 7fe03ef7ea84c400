# PPO for this task on 2 CPU cores: 16 batched envs x 256 steps per rollout, 10 epochs of 256-sample
# minibatches (SB3's default update intensity per sample), gamma 0.99, no entropy bonus.
# Measured: with world.observation=extended and reward=shaped, 66% completion on 5 obstacles after
# 200k steps (one seed, 200 validation episodes); see experiments/README.md.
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
