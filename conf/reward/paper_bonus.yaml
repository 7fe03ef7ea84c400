# Eq. (10) plus a success bonus.
terms:
  distance: 0.025
  proximity: 1.0
  collision: 100.0
  success: 100.0
