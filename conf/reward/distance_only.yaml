# Eq. (10) without the proximity term: what is the sensor term worth?
terms:
  distance: 0.025
  collision: 100.0
