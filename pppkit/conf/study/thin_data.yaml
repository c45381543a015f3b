# Thin metal at CPU scale: does the amount of training data limit the fork and the knife? Full
# PPP-Net on the recipe of `thin` (thin_common.yaml: ~1,320 training frames per object, `full`:
# thin's runs) against 4,800 extra training frames (~4,920 in all), at the same 1,500 steps; the
# validation and test frames are unchanged. A probe: one seed per cell.
#   OMP_NUM_THREADS=1 pppkit-study study=thin_data hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - thin_common
  - _self_
name: thin_data
objects: [fork, knife]
variants:
  full: []                                    # thin's full runs (same overrides and seed): 1,200 extra frames
  data4800: [data.extra_train_frames=4800]    # four times the extra frames, everything else equal
seeds: [0]
reference: full
