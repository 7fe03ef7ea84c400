# Beyond the paper: the 10 boxes of urban10, half of them moving horizontally at 1-5 m/s in a random
# direction and reflecting off the airspace's sides.
n_obstacles: 10
moving_share: 0.5
obstacle_speed_min_mps: 1.0
obstacle_speed_max_mps: 5.0
