# The planner's charge decision without the map: the target iff an axis-aligned path to it (L1 distance,
# climbs at their energy) fits in the battery; in flight, to the station only when the target is out of reach.
# The margin 0 was chosen on the tuning worlds (experiments/RESULTS.md, "The paper's inputs").
delta: 0.5
metric: reach
latch: true
margin: 0.0
