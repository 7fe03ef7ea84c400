# uavexp-tune's search space for DQN (`uavexp-tune --algo dqn`): RL Zoo's ranges (sample_dqn_params) narrowed to
# 64 batched worlds: SB3 counts train_freq in vector steps (64 transitions each) and gradient_steps per update,
# so the replay ratio is gradient_steps * batch_size / (64 * train_freq); target_update_interval and
# learning_starts are in transitions.
algo.kwargs.learning_rate: {low: 5.0e-5, high: 1.0e-3, log: true}
algo.kwargs.batch_size: {choices: [32, 64, 128, 256, 512]}
algo.kwargs.buffer_size: {choices: [100000, 300000, 600000]}
algo.kwargs.gamma: {choices: [0.98, 0.99, 0.995]}
algo.kwargs.train_freq: {choices: [1, 2, 4]}
algo.kwargs.gradient_steps: {choices: [1, 2, 4, 8]}
algo.kwargs.target_update_interval: {choices: [1000, 5000, 10000, 20000]}
algo.kwargs.learning_starts: {choices: [1000, 10000, 50000]}
algo.kwargs.exploration_fraction: {low: 0.05, high: 0.5}
algo.kwargs.exploration_final_eps: {low: 0.01, high: 0.1}
