# Beyond the paper: a Manhattan grid of 100 m blocks between streets 30-60 m wide, a building on 40 of the
# grid's 36-49 blocks (all of them when there are fewer), 30% of them taller than the airspace.
layout: grid
n_obstacles: 40
block_size_m: 100.0
street_min_m: 30.0
street_max_m: 60.0
tall_share: 0.3
