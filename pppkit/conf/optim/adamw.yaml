# AdamW (decoupled weight decay), used by the CPU demo recipe.
_target_: torch.optim.AdamW
lr: 1.0e-3
betas: [0.9, 0.999]
weight_decay: 1.0e-2
fused: true            # one fused kernel per step (CPU since torch 2.4, CUDA): the step costs ~20 % of a small model's time otherwise
