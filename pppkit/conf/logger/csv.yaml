# CSV metrics at <run>/logs/metrics.csv (the learning-curve picture is drawn from it).
_target_: lightning.pytorch.loggers.CSVLogger
name: logs
version: ""
