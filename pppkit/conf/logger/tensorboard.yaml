# TensorBoard event files under <run>/logs (needs: pip install 'pppkit[tensorboard]').
#   tensorboard --logdir outputs/train
_target_: lightning.pytorch.loggers.TensorBoardLogger
name: logs
version: ""
default_hp_metric: false
