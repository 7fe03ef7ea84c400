# The paper's hardest test world.
n_obstacles: 10
