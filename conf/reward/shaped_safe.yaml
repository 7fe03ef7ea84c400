# The shaped reward plus a scaled proximity term and a small step cost.
terms:
  progress: 0.1
  success: 100.0
  collision: 100.0
  empty_battery: 100.0
  proximity: 0.000625
  step: 0.01
