# Eq. (9) with L1 distances: axis-aligned moves fly at least the Manhattan distance.
delta: 0.5
metric: manhattan
latch: true
