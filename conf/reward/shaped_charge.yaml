# The shaped reward plus a bonus for reaching the charging station when the task says charge: without it the
# rarer charging leg gets no arrival signal, and trained agents hover just outside the station's 10 m sphere.
terms:
  progress: 0.1
  success: 100.0
  collision: 100.0
  empty_battery: 100.0
  charge: 50.0
