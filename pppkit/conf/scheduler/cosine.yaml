# Linear warm-up, then cosine decay to min_factor x lr, stepped every optimisation step over the
# whole fit (trainer.max_steps, or max_epochs x batches per epoch).
_target_: pppkit.training.schedules.warmup_cosine
warmup_steps: 50
flat_fraction: 0.0
min_factor: 0.01
interval: step
