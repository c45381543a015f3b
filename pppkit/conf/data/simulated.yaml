# Simulated polarisation data (the default): rendered once to disk by pppkit's ray caster
# (pppkit.data.write_dataset: resumable, skips finished frames), then read from the on-disk layout
# exactly like real data. Render ahead of time with `pppkit-render` (same data config).
name: sim                      # dataset name (BOP results file names: letters, digits, '.')
root: ${oc.env:PPPKIT_DATA_DIR,data_cache}/${data.name}
objects: [cup]                 # zoo names: cup teapot can fork knife bottle (or mesh configs)
camera: null                   # null = the paper's 612x512 camera; {scale: 0.5} = half resolution; or Camera fields
render:                        # pppkit.data.write_dataset arguments
  num_frames: 1000             # frames per object
  seed: 0
  workers: 2
  split: 0.1                   # training fraction (paper: ~10 % train, 90 % test)
  config: null                 # SceneConfig fields (distance, num_clutter, bits, noise, mosaic, ...)
  write_depth: true
# PolarDataModule arguments
batch_size: 16
val_batch_size: null
num_workers: 2
pin_memory: true
padding: 1.5
zoom_scale: [0.75, 1.25]       # dynamic zoom-in at training
zoom_shift: 0.25
test_bbox: gt                  # gt | pred (pred_bbox.json)
bbox_jitter: 0.0
num_points: 1000
val_split: test                # the paper has no validation split
persistent_workers: false
test_min_visib_fract: 0.1      # BOP visib_gt_min: less visible val/test instances are not evaluated
augment: null                  # photometric augmentation of training samples, e.g. {gain: [0.7, 1.4],
                               # white_balance: 0.1, shot_noise: 1.0e-4, read_noise: 2.5e-4, bits: 8, prob: 1.0}
                               # (pppkit.data.PhotometricAugment; docs/simulator.md)
