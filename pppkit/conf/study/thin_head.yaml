# Thin metal: Patch-PnP reads the predicted mask. Full PPP-Net on the recipe of `thin` (thin_common.yaml;
# `full`: the paper's head input, NOCS + normals + 2D coordinates) against `mask` (the predicted
# coverage mask as a fourth map, `model.mask_attention=concat`), at the same 1,500 steps. A coverage
# mask carries where the object's edge lies inside each boundary cell, which the NOCS and normals
# (means over the covered part of the cell) do not: sub-cell evidence of the object's extent in the
# ROI, which is what the head's depth δz = t_z / r is read from. `full` is thin_depth's `full` (the
# same configuration; its runs copied into this study's folder):
#   OMP_NUM_THREADS=1 pppkit-study study=thin_head hydra/launcher=joblib hydra.launcher.n_jobs=2 \
#     run=fork-mask-s0,knife-mask-s0
#   (then run=fork-mask-s1,knife-mask-s1 and run=fork-mask-s2,knife-mask-s2)
defaults:
  - thin_common
  - _self_
name: thin_head
objects: [fork, knife]
variants:
  full: []                                 # thin_depth's full runs (seeds 0-2)
  mask: [model.mask_attention=concat]
seeds: [0, 1, 2]
reference: full
