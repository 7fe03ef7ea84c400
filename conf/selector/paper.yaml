# Eq. (9): Euclidean distances, delta = 0.5 without line of sight, latch charge -> target after charging.
delta: 0.5
metric: euclidean
latch: true
