# Thin metal at CPU scale: does the network's width limit the fork and the knife? Full PPP-Net on
# the recipe of `thin` (thin_common.yaml: ResNet-18 encoders of width 32, `full`: thin's runs)
# against encoders of width 64 (`width64`: the torchvision width, about 4x the encoders' FLOPs),
# at the same 1,500 steps and data. A probe: one seed per cell.
#   OMP_NUM_THREADS=1 pppkit-study study=thin_width hydra/launcher=joblib hydra.launcher.n_jobs=2
defaults:
  - thin_common
  - _self_
name: thin_width
objects: [fork, knife]
variants:
  full: []                                   # thin's full runs (same overrides and seed): width 32
  width64: [model_size.encoder_width=64]     # twice the channels at every encoder stage, everything else equal
seeds: [0]
reference: full
