"""Applications on the Python API: ``uavexp-tune`` (:mod:`~uavexp.apps.tune`) and ``uavexp-demo``
(:mod:`~uavexp.apps.demo`)."""
