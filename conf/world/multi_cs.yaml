# Beyond the paper: urban5 with 3 charging stations; the charge goal is the one the selector chooses, and
# arriving at any of them charges.
n_obstacles: 5
n_charging_stations: 3
