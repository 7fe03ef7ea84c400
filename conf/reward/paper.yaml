# Eq. (10) literally: -lambda*d_goal + sum(s_i - r_FOV) while flying, -R_C on collision.
terms:
  distance: 0.025
  proximity: 1.0
  collision: 100.0
