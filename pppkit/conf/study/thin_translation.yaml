# Thin metal: train the NOCS for the translation a PnP solver reads from them. Full PPP-Net on the
# recipe of `thin` (thin_common.yaml; `full`: thin's run) with TranslationFitLoss at weight 1 and
# 0.1 (the translation the predicted NOCS give under the true rotation, against the true one), at
# the same 1,500 steps. Seed 0 of every variant, then seed 1 of `full` and `tfit_tenth`, then seed 2 of
# the fork's `full` and `tfit_tenth`:
#   OMP_NUM_THREADS=1 pppkit-study study=thin_translation hydra/launcher=joblib hydra.launcher.n_jobs=2 \
#     run=fork-full-s0,fork-tfit-s0,fork-tfit_tenth-s0,knife-full-s0,knife-tfit-s0,knife-tfit_tenth-s0
#   OMP_NUM_THREADS=1 pppkit-study study=thin_translation hydra/launcher=joblib hydra.launcher.n_jobs=2 \
#     run=fork-full-s1,fork-tfit_tenth-s1,knife-full-s1,knife-tfit_tenth-s1
#   OMP_NUM_THREADS=1 pppkit-study study=thin_translation hydra/launcher=joblib hydra.launcher.n_jobs=2 \
#     run=fork-full-s2,fork-tfit_tenth-s2
defaults:
  - thin_common
  - _self_
name: thin_translation
objects: [fork, knife]
variants:
  full: []                                         # thin's run
  tfit: [loss.translation_fit.weight=1.0]
  tfit_tenth: [loss.translation_fit.weight=0.1]
seeds: [0, 1, 2]                                   # tfit (weight 1) ran seed 0 only: it broke the maps
reference: full
