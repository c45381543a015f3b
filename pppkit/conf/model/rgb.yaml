# Ablation (paper Table 1, row 1): RGB only — the mean of the four polarised images into one
# encoder; no AOLP/DOLP, no priors, no normals head.
defaults:
  - pppnet
  - _self_

priors: null
branches:
  polar: null
  physical: null
  rgb:
    fusion: {_target_: pppkit.models.MeanImage, _partial_: true, image_channels: "${model.image_channels}"}
    encoder: {_target_: pppkit.models.ResNetEncoder, _partial_: true, depth: "${model_size.encoder_depth}",
              width: "${model_size.encoder_width}"}
heads:
  normals: false
