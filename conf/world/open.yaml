# The paper's world without obstacles.
n_obstacles: 0
