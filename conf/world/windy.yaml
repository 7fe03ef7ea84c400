# Beyond the paper: urban5 with a horizontal wind of 2-8 m/s from a random direction per episode; the
# rotors work at the airspeed |v_ground - wind| (docs/model.md, "Wind"). Steady: gusts on it are the
# `gusty` preset (or world.wind_gust_std_mps=...).
n_obstacles: 5
wind_speed_min_mps: 2.0
wind_speed_max_mps: 8.0
