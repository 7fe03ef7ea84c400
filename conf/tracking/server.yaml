# An MLflow tracking server (start one with: mlflow server --host 127.0.0.1 --port 5000 ...).
uri: http://127.0.0.1:5000
experiment: uavexp
# The experiment's description in the MLflow UI (markdown), set when a run creates the experiment.
description: >-
  Runs of uavexp-train and uavexp-eval with the project's defaults unless their overrides say otherwise.
run_name: null
log_model: true
# A job goes on while the tracking server does not answer, its records kept on local disk and delivered
# when it is back; at its end it waits this many seconds for the server, then exits 1 (in a sweep, the next
# jobs run) and uavexp-sync delivers them later.
outage_limit_s: 300
