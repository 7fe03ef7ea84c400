# The paper's training world: 5 boxes in 1 km x 1 km x 160 m (Sec. IV).
n_obstacles: 5
