# Harder than the paper: 30 boxes of the paper's generator (sizes 20-150 m, heights 20-160 m; the ground
# fill cap lowers the largest side to 100 m so that 30 fit, docs/model.md "crowded worlds").
n_obstacles: 30
