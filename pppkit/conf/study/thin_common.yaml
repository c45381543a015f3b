# What thin and thin_glass share (not a study of its own): the recipe `thin_drivers` chose, the
# same for every variant and object (equal steps): coverage targets, 32x32 maps (ROI 64 -> 32) and
# ~1,320 frames fitted per object, its `maps32_more` run (fork, seed 0: Patch-PnP 39.4 %,
# RANSAC-PnP 25.8 %, both the best of the five drivers; docs/results.md). The data is
# simulator.yaml's (`study_cpu`, the dataset of `core`): the extra frames only train, so the test
# frames are core's.
defaults:
  - simulator
  - _self_
name: thin_common
overrides:
  - data.roi.targets=coverage
  - data.extra_train_frames=1200     # training-only frames per object (ids from 100000 on)
recipes:
  demo:                # simulator.yaml's CPU recipe at the small size with 32x32 maps
    - model/size=small32
    - data.name=study_cpu
    - data.render.num_frames=1500      # per object: ~150 train (30 of them validation), ~1350 test
    - data.render.train_fraction=0.1
    - data.val_fraction=0.2
    - data.batch_size=16
    - trainer.max_steps=1500
    - trainer.val_check_interval=150
  paper:               # GPU: experiment=paper at the paper's size (64x64 maps already), the same data regime
    - data.name=study_paper
    - data.render.num_frames=1500
    - data.render.train_fraction=0.1
    - data.val_fraction=0.2
    - data.batch_size=16
