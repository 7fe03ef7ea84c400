# 4000 mAh at 14.8 V (213 kJ, ~17 km): the battery almost never matters.
battery_preset: lipo4s
