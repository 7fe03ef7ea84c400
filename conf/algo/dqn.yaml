# Stable-Baselines3's DQN, defaults except a smaller replay buffer.
name: dqn
kwargs:
  buffer_size: 100000
  learning_starts: 1000
