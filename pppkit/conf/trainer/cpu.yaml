# Lightning Trainer on the CPU (one process).
accelerator: cpu
devices: 1
strategy: auto
num_nodes: 1
precision: 32-true
max_epochs: 200
max_steps: -1
max_time: null         # wall-clock limit, e.g. "00:00:05:00" (DD:HH:MM:SS): training stops there
check_val_every_n_epoch: 10
val_check_interval: null   # int: validate every N optimisation steps (with check_val_every_n_epoch: null)
log_every_n_steps: 10
num_sanity_val_steps: 0
gradient_clip_val: null
deterministic: false
benchmark: false
enable_progress_bar: true
limit_train_batches: null
limit_val_batches: null
fast_dev_run: false
