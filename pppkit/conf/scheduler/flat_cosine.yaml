# GDRNPP's flat-then-anneal: warm-up, the peak lr until 72 % of the steps, then cosine decay.
_target_: pppkit.training.schedules.warmup_cosine
warmup_steps: 50
flat_fraction: 0.72
min_factor: 0.0
interval: step
