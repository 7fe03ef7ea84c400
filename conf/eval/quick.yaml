obstacles: [0, 5, 10]
episodes: 50
seed: 1000000
trajectories: 4
