# The learning rate of every parameter group, logged each step (needs a logger).
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
