# Stable-Baselines3's A2C with its defaults.
name: a2c
kwargs: {}
