# Fusion ablation: everything (polarised images, AOLP, DOLP, prior normals) stacked into ONE
# encoder (Deep-SfP style) instead of PPP-Net's two branches.
defaults:
  - pppnet
  - _self_

branches:
  polar: null
  physical: null
  joint:
    fusion: {_target_: pppkit.models.ConcatInputs, _partial_: true, image_channels: "${model.image_channels}", polar_channels: 1,
             normals: true}
    encoder: {_target_: pppkit.models.ResNetEncoder, _partial_: true, depth: "${model_size.encoder_depth}",
              width: "${model_size.encoder_width}"}
