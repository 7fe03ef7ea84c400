# 4000 "mAh" read as 4000 J (~317 m): many episodes are infeasible.
battery_preset: literal
