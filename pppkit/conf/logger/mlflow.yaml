# MLflow tracking (needs: pip install mlflow). Without tracking_uri the runs go to <run>/mlruns.
_target_: lightning.pytorch.loggers.MLFlowLogger
experiment_name: pppkit
run_name: null
tracking_uri: null
