# Ablation (paper Table 1): the four polarised RGB images (+ AOLP, DOLP), no physical-priors
# branch, no normals head.
defaults:
  - pppnet
  - _self_

branches:
  physical: null
heads:
  normals: false
