# Ablation (paper Table 1): polarised RGB (+ AOLP, DOLP) with the normals output head, no
# physical-priors branch.
defaults:
  - pppnet
  - _self_

branches:
  physical: null
