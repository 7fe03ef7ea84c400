"""What the runs say: the records' tables and statistics, the figures and replays, and the study reports.

- :mod:`~uavexp.report.tables`: rates with Wilson intervals, SPL, the paper's Table II.
- :mod:`~uavexp.report.aggregate`: statistics across training seeds and test worlds.
- :mod:`~uavexp.report.figures` and :mod:`~uavexp.report.replays`: drawings of curves and flights.
- :mod:`~uavexp.report.study`: ``uavexp-report``'s comparison of an MLflow experiment's runs;
  :mod:`~uavexp.report.benchmark` its methods x families form, :mod:`~uavexp.report.heldout` the held-out test.

It draws and tabulates what the experiment produced; it flies no episode (``uavexp.experiment.flights`` does).
"""
