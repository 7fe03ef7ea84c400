# A full battery flies 3 km at 10 m/s (NOTES.md: the paper's units are missing; this keeps charging relevant).
battery_preset: paper
