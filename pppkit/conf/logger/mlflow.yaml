# MLflow tracking (needs: pip install mlflow). Without tracking_uri: a file store in the run directory.
_target_: lightning.pytorch.loggers.MLFlowLogger
experiment_name: pppkit
run_name: null
tracking_uri: null
