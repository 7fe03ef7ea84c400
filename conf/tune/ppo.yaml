# uavexp-tune's default search space: PPO's update on the recipe (conf/config.yaml). Each key is a config key;
# {low, high} is a range (integers when both are integers; log: true samples it on a log scale), {choices} a list.
algo.kwargs.learning_rate: {low: 1.0e-4, high: 1.0e-3, log: true}
algo.kwargs.n_epochs: {low: 3, high: 10}
algo.kwargs.batch_size: {choices: [128, 256, 512]}
algo.kwargs.gamma: {choices: [0.98, 0.99, 0.995]}
algo.kwargs.ent_coef: {low: 0.0, high: 0.01}
