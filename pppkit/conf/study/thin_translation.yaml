# Thin metal: train the NOCS for the translation a PnP solver reads from them. Full PPP-Net on the
# recipe of `thin` (thin_common.yaml; `full`: thin's run) with TranslationFitLoss at weight 1 and
# 0.1 (the translation the predicted NOCS give under the true rotation, against the true one), at
# the same 1,500 steps. A probe: one seed.
#   OMP_NUM_THREADS=1 pppkit-study study=thin_translation hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - thin_common
  - _self_
name: thin_translation
objects: [fork, knife]
variants:
  full: []                                         # thin's run
  tfit: [loss.translation_fit.weight=1.0]
  tfit_tenth: [loss.translation_fit.weight=0.1]
seeds: [0]
reference: full
