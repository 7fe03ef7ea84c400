# Harder than the paper: 20 boxes, taller on average, so flying over works less often.
n_obstacles: 20
obstacle_height_min_m: 60.0
obstacle_height_max_m: 200.0
