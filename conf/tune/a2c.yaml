# uavexp-tune's search space for A2C (`uavexp-tune --algo a2c`): RL Zoo's ranges (sample_a2c_params) narrowed
# to 64 batched worlds on 2 CPU cores: n_steps per world per update (SB3's default 5), RMSprop or Adam.
algo.kwargs.learning_rate: {low: 1.0e-4, high: 3.0e-3, log: true}
algo.kwargs.n_steps: {choices: [5, 8, 16, 32, 64]}
algo.kwargs.gamma: {choices: [0.98, 0.99, 0.995]}
algo.kwargs.gae_lambda: {choices: [0.9, 0.95, 0.98, 1.0]}
algo.kwargs.ent_coef: {low: 0.0, high: 0.01}
algo.kwargs.vf_coef: {low: 0.25, high: 1.0}
algo.kwargs.max_grad_norm: {choices: [0.5, 1.0, 5.0]}
algo.kwargs.use_rms_prop: {choices: [true, false]}
algo.kwargs.normalize_advantage: {choices: [true, false]}
