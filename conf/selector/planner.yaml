# Path-aware charge decision: the shortest lattice paths to the target and the charging station, 10% margin.
delta: 0.5
metric: planner
latch: true
margin: 0.1
