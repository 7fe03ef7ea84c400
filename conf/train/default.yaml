timesteps: 600000
n_envs: 64
eval_freq: 50000
eval_episodes: 200
checkpoint_freq: 50000
torch_threads: null
progress_bar: true
# Without a terminal (or a progress bar): one line of training progress every this many env steps.
log_every: 50000
