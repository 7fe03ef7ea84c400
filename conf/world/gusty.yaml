# Beyond the paper: windy (urban5, a 2-8 m/s wind from a random direction per episode) with gusts on the
# wind, per horizontal axis exponentially correlated noise of 2 m/s standard deviation and 5 s correlation
# time (docs/model.md, "Wind"). A row of the benchmark (where the oracle, planning with the steady wind, is no ceiling).
n_obstacles: 5
wind_speed_min_mps: 2.0
wind_speed_max_mps: 8.0
wind_gust_std_mps: 2.0
wind_gust_time_s: 5.0
