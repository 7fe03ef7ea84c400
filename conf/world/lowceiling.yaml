# Harder than the paper: a 100 m ceiling under boxes up to 160 m, so many must be flown around.
n_obstacles: 10
h_max_m: 100.0
