# Episode replays of the evaluation: a GIF and a 3D PNG per episode, logged under replays/.
# Episodes per obstacle count (0: none); the first success and each failure cause that occurred are included.
episodes: 2
