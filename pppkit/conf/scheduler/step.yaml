# The paper's schedule: lr halved every 50 epochs (StepLR, stepped once per epoch).
_target_: torch.optim.lr_scheduler.StepLR
step_size: 50
gamma: 0.5
interval: epoch
