# A dataset already on disk in the PPP-Net layout (the authors' real data, or anything written by
# pppkit-render): root/<object>/pol/{id:06d}_{0,45,90,135}.png, mask_visib/, gt_normals_visib/,
# gt_nocs_visib/, scene_gt.json (metres), scene_gt_info.json, [scene_camera.json, pred_bbox.json],
# root/models/models_info.json (+ obj_XXXXXX.ply) and root/split.json. See docs/own-camera.md.
#   pppkit-train data=layout data.root=/data/ppp data.objects=[teapot]
name: real
root: ???
objects: null                  # object folders to use (null = every object in split.json)
camera: null                   # unused for on-disk data (scene_camera.json / the paper's camera)
render: null                   # never render into a real dataset
extra_train_frames: 0          # also train on this many frames per object of split.json's "extra_train" (pppkit renders)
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
test_bbox: gt                  # pred: use root/<object>/pred_bbox.json detections at test time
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
