# @package _global_
# The paper's own inputs as it writes them: the `default` observation (sensors, the target's and the charging
# station's offsets, battery, task flag, altitude) and eq. (9)'s charge decision (the `paper` selector). The
# fields' defaults: gym.make("uavexp/UAVNav-v0") without a setting is this one.
defaults:
  - override /selector: paper

world:
  observation: default
  near_field_m: 100.0
