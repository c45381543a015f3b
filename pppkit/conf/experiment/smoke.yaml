# @package _global_
# A one-minute end-to-end run on the CPU: render a small simulated dataset, train the full PPP-Net
# at the tiny size for a few dozen optimisation steps, evaluate the best checkpoint on the test
# split with both solvers (Patch-PnP and RANSAC-PnP) and write the report, BOP files and pictures.
#   pppkit-train experiment=smoke
# It checks that everything works, not that anything is learnt: the figures stay near 0.
defaults:
  - override /model/size: tiny
  - override /trainer: cpu

model_size:
  encoder_width: 16               # ResNet-18 at a quarter of its width: seconds per step, not tens

data:
  name: smoke
  objects: [can]
  camera: {scale: 0.2}            # 122 x 102 pixels
  render:
    num_frames: 24
    train_fraction: 0.5
    workers: 0
    write_depth: false
  batch_size: 4
  num_workers: 0
  num_points: 200
trainer:
  max_steps: 40
  max_epochs: -1
  val_check_interval: 20          # validate (and choose the checkpoint) every 20 optimisation steps
  check_val_every_n_epoch: null
  log_every_n_steps: 5
eval:
  overlays: 4
  sheet: 2
