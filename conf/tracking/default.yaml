# null: sqlite:///<project root>/outputs/mlflow.db (absolute, whatever the working directory).
uri: null
experiment: uavexp
run_name: null
log_model: true
