# @package _global_
# Map-free, the paper's inputs: nothing reads the map. The moves from the `lookahead` observation (what the
# UAV senses), the charge decision from the `reach` selector (the battery and the UAV's and the target's
# positions). The setting of uavexp.load_policy("paper_inputs") and the benchmark's map-free half.
defaults:
  - override /selector: reach

world:
  observation: lookahead
  near_field_m: 30.0
