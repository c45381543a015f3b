# Thin metal and glass at CPU scale: RGB alone vs full PPP-Net on the fork, the knife and the bottle,
# 2 seeds, on the recipe `thin_drivers` chooses (thin_common.yaml).
#   OMP_NUM_THREADS=1 pppkit-study study=thin hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - thin_common
  - _self_
name: thin
objects: [fork, knife, bottle]
variants:
  rgb: [model=rgb]
  full: []
seeds: [0, 1]
reference: rgb
