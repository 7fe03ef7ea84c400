# uavexp-tune's search space for PPO (`uavexp-tune --algo ppo`, and the default): RL Zoo's ranges
# (rl_zoo3/hyperparams_opt.py, sample_ppo_params) narrowed to 64 batched worlds on 2 CPU cores. Each key is a
# config key; {low, high} is a range (integers when both are integers; log: true samples it on a log scale),
# {choices} a list. One tuning protocol for every learned method: experiments/tuning.yaml.
algo.kwargs.learning_rate: {low: 1.0e-4, high: 1.0e-3, log: true}
algo.kwargs.n_epochs: {low: 3, high: 10}
algo.kwargs.batch_size: {choices: [128, 256, 512, 1024]}
algo.kwargs.gamma: {choices: [0.98, 0.99, 0.995]}
algo.kwargs.ent_coef: {low: 0.0, high: 0.01}
algo.kwargs.n_steps: {choices: [16, 32, 64, 128]}
algo.kwargs.gae_lambda: {choices: [0.9, 0.95, 0.98]}
algo.kwargs.clip_range: {choices: [0.1, 0.2, 0.3]}
