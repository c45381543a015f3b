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
  full: []
  # glass: [model.priors...]   # placeholder: the transmitted-priors option of PolarPriors (a `model.priors`
  #                            # key; which objects transmit is in their facts, like eta) is not on main yet.
  #                            # Until this variant is added, `full` repeats thin's bottle-full-s0.
seeds: [0]
reference: full
