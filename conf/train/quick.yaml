# A smoke test: a few thousand steps.
timesteps: 4096
n_envs: 8
eval_freq: 0
eval_episodes: 20
checkpoint_freq: 2048
progress_bar: false
log_every: 2048
