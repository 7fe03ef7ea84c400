# Only progress shaping and the success bonus: what are the penalties worth?
terms:
  progress: 0.1
  success: 100.0
