# The paper's protocol: 1000 episodes for each of 0, 5 and 10 obstacles, seeds held out from training.
obstacles: [0, 5, 10]
episodes: 1000
seed: 1000000
deterministic: true
batch_size: 500
trajectories: 4
