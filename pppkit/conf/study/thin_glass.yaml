# Thin metal and glass at CPU scale, the glass stage: the bottle's priors with the transmitted
# model (k interfaces of a thin-walled vessel) against the single-interface diffuse model, full
# PPP-Net, one seed, on the recipe of `thin` (thin_common.yaml).
#   OMP_NUM_THREADS=1 pppkit-study study=thin_glass hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - thin_common
  - _self_
name: thin_glass
objects: [bottle]
variants:
  full: []                                      # the bottle's priors with its 4 interfaces (its facts)
  single_interface: [model.priors.transmitted=false]   # the single-interface diffuse model, as before
seeds: [0]
reference: single_interface
