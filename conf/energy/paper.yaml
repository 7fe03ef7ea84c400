# A full battery flies 3 km at 10 m/s: the paper's battery has no voltage, and this keeps charging relevant
# (docs/model.md, 'Energy model').
battery_preset: paper
