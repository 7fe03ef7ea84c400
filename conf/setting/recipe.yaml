# @package _global_
# The recipe's information setting, uavexp-train's default: the moves from what the UAV senses (the
# `lookahead` observation: the default one, the current goal's offset at near-field scale, and per move
# whether it arrives and whether it touches a box), the charge decision from the map (the `planner`
# selector: shortest lattice paths). Without the near-field offset (30 m) PPO rarely learns the last strides
# onto the target (the default observation resolves them at 1/1000 of the airspace); experiments/README.md.
defaults:
  - override /selector: planner

world:
  observation: lookahead
  near_field_m: 30.0
