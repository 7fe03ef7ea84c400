# null: sqlite:///<project root>/outputs/mlflow.db (absolute, whatever the working directory).
uri: null
experiment: uavexp
# The experiment's description in the MLflow UI (markdown), set when a run creates the experiment.
description: >-
  Runs of uavexp-train and uavexp-eval with the project's defaults unless their overrides say otherwise.
run_name: null
log_model: true
# Seconds a job goes on while the tracking server does not answer, keeping its records on local disk
# (delivered when the server is back; past the limit the job fails, and uavexp-sync delivers them later).
outage_limit_s: 300
