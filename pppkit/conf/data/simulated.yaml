# Simulated polarisation data (the default): rendered once to disk by pppkit's ray caster
# (pppkit.data.write_dataset: resumable, skips finished frames), then read from the on-disk layout
# exactly like real data. Render ahead of time with `pppkit-render` (same data config).
name: sim                      # dataset name (BOP results file names keep its letters and digits)
root: ${oc.env:PPPKIT_DATA_DIR,data_cache}/${data.name}
objects: [cup]                 # zoo names: cup teapot can fork knife bottle (or mesh configs)
camera: null                   # null = the paper's 612x512 camera; {scale: 0.5} = half resolution; or Camera fields
render:                        # pppkit.data.write_dataset arguments
  num_frames: 1000             # frames per object
  seed: 0
  workers: 2
  train_fraction: 0.1          # training fraction (paper: ~10 % train, 90 % test)
  val_fraction: ${data.val_fraction}  # of the training frames, written to split.json as "val"
  extra_train_frames: ${data.extra_train_frames}  # training-only frames beyond num_frames (split.json "extra_train")
  config: null                 # SceneConfig fields (distance, num_clutter, bits, noise, mosaic, ...)
  write_depth: true
overwrite: false               # true: replace a dataset under this root rendered with other settings (fingerprint.json)
# PolarDataModule arguments
extra_train_frames: 0          # the data regime: 0 = the base split (paper: ~10 % train); N = also train on N extra
                               # frames per object (rendered with ids from 100000 on; validation and test unchanged)
batch_size: 16
val_batch_size: null
num_workers: 2
pin_memory: true
roi:                           # pppkit.geometry.RoiConfig: the ROI geometry of training, evaluation and the Predictor
  in_size: ${oc.select:model.in_size,256}  # the model's ROI side and map side (stored in the checkpoint with the rest)
  out_size: ${oc.select:model.out_size,64}
  padding: 1.5                 # ROI side / longer box side
  zoom_scale: [0.75, 1.25]     # dynamic zoom-in at training
  zoom_shift: 0.25
  bbox_jitter: 0.0             # test-time box jitter (fraction of the box size)
  targets: coverage            # output-grid ground truth: coverage (each cell's covered area fraction, coverage-weighted
                               # NOCS / normals) | nearest (the mask pixel at each cell centre: loses parts thinner than a cell)
test_bbox: gt                  # gt | pred (pred_bbox.json)
test_detections: null           # with test_bbox=pred: a BOP detections JSON instead of pred_bbox.json (docs/metrics.md)
num_points: 1000
val_split: val                 # validation (checkpoint choice) on "val": training frames held out; "test" warns
val_fraction: 0.1              # share of the training frames for validation (derived when split.json has no "val")
persistent_workers: true       # with num_workers > 0 the workers (and their frame caches) live across epochs
prefetch_batches: 2            # with num_workers: 0, batches a thread prepares ahead of the step (0 = off; same batches)
cache_bytes: 4294967296        # in-memory cache of decoded frames, bytes (4 GiB; 0 = off); per worker: / num_workers
test_min_visib_fract: 0.1      # BOP visib_gt_min: less visible val/test instances are not evaluated
augment: null                  # photometric augmentation of training samples, e.g. {gain: [0.7, 1.4],
                               # white_balance: 0.1, shot_noise: 1.0e-4, read_noise: 2.5e-4, bits: 8, prob: 1.0}
                               # (pppkit.data.PhotometricAugment; docs/simulator.md)
etas: null                     # refractive index for the priors instead of each object's own: a float for every object
                               # (the eta ablation: data.etas=1.5) or {name: eta}; training, validation and test alike
