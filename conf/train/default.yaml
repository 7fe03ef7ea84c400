timesteps: 600000
n_envs: 64
eval_freq: 50000
eval_episodes: 200
checkpoint_freq: 50000
torch_threads: null
progress_bar: true
