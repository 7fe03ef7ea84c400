# Stable-Baselines3's PPO with its default hyperparameters, as the paper used it.
name: ppo
kwargs: {}
