# A team's MLflow tracking server that asks for a login (MLflow's basic-auth app, on PostgreSQL, artifacts served
# by it; docs/scaling_out.md, "A team server"). Its address: MLflow's own MLFLOW_TRACKING_URI if set, else
# tracking.uri=http://HOST:PORT; the login only in MLflow's MLFLOW_TRACKING_USERNAME and MLFLOW_TRACKING_PASSWORD
# (a URI holding a login is refused: it would be recorded with every run).
uri: ${oc.env:MLFLOW_TRACKING_URI,http://127.0.0.1:5000}
experiment: uavexp
# The experiment's description in the MLflow UI (markdown), set when a run creates the experiment.
description: >-
  Runs of uavexp-train and uavexp-eval with the project's defaults unless their overrides say otherwise.
run_name: null
log_model: true
# Seconds a job goes on while the tracking server does not answer, keeping its records on local disk
# (delivered when the server is back; past the limit the job fails, and uavexp-sync delivers them later).
outage_limit_s: 300
