"""The experiment: the episodes and their flights, the evaluation protocol and training, on the typed config of
:mod:`uavexp.config` and the processes of :mod:`uavexp.runtime`.

- :mod:`~uavexp.experiment.evaluate`: batched episodes -> one record each.
- :mod:`~uavexp.experiment.flights`: episodes flown again and traced, for the figures and replays.
- :mod:`~uavexp.experiment.protocol`: a run's evaluation: records, tables, figures, replays, logged.
- :mod:`~uavexp.experiment.train`: config -> env -> model -> learn, with checkpoints and validation.

It reads no Hydra (``uavexp.cli`` composes the config) and writes MLflow only through ``uavexp.tracking``.
"""

#: The modules a forkserver imports once for an evaluation's workers (:func:`uavexp.runtime.prestart`): torch and
#: SB3, the episode loop and the figures, and the compiled searches loaded (:mod:`uavexp.experiment.warm`).
WORKER_MODULES = (
    "uavexp.agents.learned",
    "uavexp.experiment.flights",
    "uavexp.report.figures",
    "uavexp.experiment.warm",
)
