# Weights & Biases (needs: pip install wandb; `wandb login`, or offline: true to sync later).
_target_: lightning.pytorch.loggers.WandbLogger
project: pppkit
name: null
offline: false
