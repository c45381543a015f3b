# Thin metal at CPU scale: does the training budget limit the fork and the knife? Full PPP-Net on
# the recipe of `thin` (thin_common.yaml) at 1,500 steps (`full`: thin's runs) against 3,000 steps
# (`steps3000`, the cosine schedule stretched over them), one seed. A probe: one seed per cell.
#   OMP_NUM_THREADS=1 pppkit-study study=thin_steps hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - thin_common
  - _self_
name: thin_steps
objects: [fork, knife]
variants:
  full: []                                # thin's full runs (same overrides and seed): 1,500 steps
  steps3000: [trainer.max_steps=3000]     # twice the optimisation steps, everything else equal
seeds: [0]
reference: full
