# Potential-based progress shaping (+1 per stride towards the goal), success bonus, crash and empty-battery penalties.
terms:
  progress: 0.1
  success: 100.0
  collision: 100.0
  empty_battery: 100.0
