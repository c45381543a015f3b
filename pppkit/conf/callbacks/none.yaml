# No extra callbacks (the best/last checkpoints are always there: see `checkpoint` in train.yaml).
