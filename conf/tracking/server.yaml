# An MLflow tracking server (start one with: mlflow server --host 127.0.0.1 --port 5000 ...).
uri: http://127.0.0.1:5000
experiment: uavexp
run_name: null
log_model: true
