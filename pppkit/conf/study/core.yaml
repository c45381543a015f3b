# The paper's central claim (Table 1, first and last rows): RGB alone vs full PPP-Net, per object, 2 seeds.
#   pppkit-study study=core
defaults:
  - simulator
  - _self_
name: core
objects: [cup, fork, knife, bottle]
variants:
  rgb: [model=rgb]
  full: []
seeds: [0, 1]
reference: rgb         # the variant the others are compared with in study.md
