# Learning-rate monitor and early stopping on the checkpoint's figure; pick single ones with
# callbacks=lr_monitor, or several with callbacks=[lr_monitor,early_stopping].
defaults:
  - lr_monitor
  - early_stopping
  - _self_
