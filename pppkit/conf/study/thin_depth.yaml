# Thin metal: the depth term of the pose loss as the relative error of the decoded depth. Full PPP-Net
# on the recipe of `thin` (thin_common.yaml; `full`: thin's run, the paper's L_z = |δẑ − δz|) against
# `relz` (L_z = |δẑ − δz| / δz = |t̂_z − t_z| / t_z, `loss.pose.depth=relative`), at the same 1,500 steps.
# The fork's depth error is largest on its small boxes (large zoom ratio), which the absolute form
# weighs least. `full` is thin_translation's `full` (the same configuration; its runs copied into this
# study's folder), plus the knife's seed 2, trained here with the relz runs:
#   OMP_NUM_THREADS=1 pppkit-study study=thin_depth hydra/launcher=joblib hydra.launcher.n_jobs=2 \
#     run=fork-relz-s0,knife-relz-s0
#   (then run=fork-relz-s1,knife-relz-s1, run=fork-relz-s2,knife-full-s2 and run=knife-relz-s2)
defaults:
  - thin_common
  - _self_
name: thin_depth
objects: [fork, knife]
variants:
  full: []                                 # thin_translation's full runs (seeds 0-2 fork, 0-1 knife)
  relz: [loss.pose.depth=relative]
seeds: [0, 1, 2]
reference: full
