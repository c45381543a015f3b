# Stop when the checkpoint's validation figure has not improved for `patience` validations.
early_stopping:
  _target_: lightning.pytorch.callbacks.EarlyStopping
  monitor: ${checkpoint.monitor}
  mode: ${checkpoint.mode}
  patience: 10
