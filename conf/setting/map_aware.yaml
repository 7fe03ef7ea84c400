# @package _global_
# Map-aware: the moves and the charge decision both read the map. The `guided` observation (the lookahead
# one plus, per move, whether it follows a shortest lattice path to the current goal) and the `planner`
# selector. The setting of the shipped default policy, uavexp.load_policy(), and the benchmark's map-aware half.
defaults:
  - override /selector: planner

world:
  observation: guided
  near_field_m: 30.0
