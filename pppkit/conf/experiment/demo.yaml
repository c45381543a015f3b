# @package _global_
# The CPU demo (`make demo`, `pppkit-demo`): full PPP-Net (dual encoders + physical priors) at the
# small CPU size (ResNet-18 of width 32, ROI 64 -> 16, decoder width 64), trained for a fixed number of
# optimisation steps on a simulated teapot (half-resolution camera 306x256, tabletop poses:
# upright, any yaw, camera 15-75 deg above the table). The paper trains on ~10 % of its frames for
# 200 epochs; a few minutes of CPU need more, more varied frames instead: 90 % of the frames
# train (5 % of those validate and choose the checkpoint), 10 % are the test split.
# Recipe: AdamW lr 2e-3 (Patch-PnP at a quarter of it), 50 warm-up steps then cosine to 1 %,
# stepped per optimisation step, gradient clipping at 5, mild dynamic zoom-in; Patch-PnP sees
# ground-truth maps for a share of the samples falling from 1 to 0 over the first 300 steps;
# a wider Patch-PnP whose rotation loss weighs 3x, with a third of its gradient reaching the maps.
# The paper's recipe is one override away: optim=adam scheduler=step. Use experiment=paper on a GPU.
defaults:
  - override /model/size: small
  - override /trainer: cpu
  - override /optim: adamw
  - override /scheduler: cosine

model_size:
  encoder_width: 32             # half-width ResNet-18: ~2.4x faster encoders on the CPU, similar accuracy per step
  pnp: {hidden: 128, fc_dims: [512, 256], num_groups: 32}   # the small size's head is 64 / [256, 128]
model:
  pnp_grad: 0.3333333           # with loss.pose.w_rot=3: the trunk gets the pose gradient of w_rot=1
loss:
  pose: {w_rot: 3.0}            # with the wider head: 18 -> 7 deg in 600 steps on ground-truth maps (benchmarks/patch_pnp_head.py)
teacher:
  steps: 300                    # Patch-PnP learns the pose mapping from ground truth while the decoder learns the maps
lr_factors:
  pnp: 0.25                     # Patch-PnP stalls at the trunk's lr 2e-3

data:
  name: demo
  objects: [teapot]
  camera: {scale: 0.5}
  render:
    num_frames: 1500
    train_fraction: 0.9
    workers: 2
    write_depth: false
    config: {rotation: upright}
  val_fraction: 0.05            # ~67 validation frames choose the checkpoint
  batch_size: 16
  num_workers: 0                # on 2 cores a loader process competes with the 2 compute threads
  roi: {zoom_scale: [0.9, 1.1], zoom_shift: 0.1}
optim:
  lr: 2.0e-3
  weight_decay: 1.0e-2
trainer:
  max_steps: 750                # about a quarter of an hour of `make demo` on 2 cores (install included)
  max_epochs: -1
  val_check_interval: 150       # validate every 150 optimisation steps (across epochs)
  check_val_every_n_epoch: null
  gradient_clip_val: 5.0
  log_every_n_steps: 10
checkpoint:
  monitor: val/${pnp.primary}/add_s@0.1d
  mode: max
eval:
  max_samples: null             # every test ROI
  overlays: 8
  sheet: 4
