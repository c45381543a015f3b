# Adam, the paper's optimizer (lr 1e-4). Any torch optimizer works: set `_target_` and its kwargs.
_target_: torch.optim.Adam
lr: 1.0e-4
betas: [0.9, 0.999]
weight_decay: 0.0
