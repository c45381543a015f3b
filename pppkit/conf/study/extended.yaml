# Ablations on the hard materials (metal fork, glass bottle), one seed: Table 1's middle rows, the
# fusion (Table A3), perspective vs orthographic priors, eta = 1.5 for every object (Table A5).
# Compare with core's rgb / full runs of seed 0 on the same data.
#   pppkit-study study=extended
defaults:
  - simulator
  - _self_
name: extended
objects: [fork, bottle]
variants:
  polar_rgb: [model=polar_rgb]
  polar_rgb_normals: [model=polar_rgb_normals]
  concat: [model=concat]
  orthographic: ["model.priors.projection=orthographic"]   # every pixel viewed along the optical axis
  eta15: [data.etas=1.5]         # the priors use eta = 1.5 for every object, at training and test
seeds: [0]
