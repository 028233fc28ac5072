# MLflow tracking: one parent run per pipeline invocation, one nested run per stage job.
enabled: true
uri: sqlite:///results/mlflow.db  # the environment variable MLFLOW_TRACKING_URI overrides it
artifacts: results/mlruns         # artifact root of a newly created experiment
experiment: icrcage
