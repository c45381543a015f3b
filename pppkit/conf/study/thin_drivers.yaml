# Thin metal at CPU scale, stage 1: what lifts the fork, one driver at a time from `base` (coverage
# targets, 16x16 maps, the ~10 % training split), one seed, full PPP-Net. `thin` then runs the
# recipe these runs choose. Compare each variant with `base` (same data, seed and steps).
#   OMP_NUM_THREADS=1 pppkit-study study=thin_drivers hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - simulator
  - _self_
name: thin_drivers
objects: [fork]
variants:
  base: []                                  # coverage targets, 16x16 maps, ~120 frames fitted
  nearest: [data.roi.targets=nearest]           # coverage targets off: the centre pixel's mask per cell
  maps32: [model/size=small32]              # 32x32 maps (ROI 64 -> 32)
  more_data: [data.extra_train_frames=1200] # ~1,320 frames fitted; validation and test frames unchanged
  maps32_more: [model/size=small32, data.extra_train_frames=1200]   # both: the candidate recipe of `thin`
seeds: [0]
reference: base
