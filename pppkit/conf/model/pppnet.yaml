# PPP-Net, full model, composed from pppkit's blocks (every node with a _target_ is one block):
# physical priors -> two branches (polarised images + AOLP/DOLP, and the prior normals), each an
# input block feeding a ResNet encoder -> skip decoder -> mask/normals/NOCS heads -> Patch-PnP.
# Size: model/size=paper (default: ResNet-34, ROI 256 -> 64, decoder 256), cpu, small or tiny
# (they set the `model_size` node that the blocks below read).
# Swap one block by an override, e.g.
#   pppkit-train model.branches.physical.encoder._target_=mypkg.MyEncoder
# (each branch builds its input block, then its encoder with in_channels = the block's
# out_channels; an encoder returns a feature pyramid and lists its .channels per level).
defaults:
  - size: paper
  - _self_

_target_: pppkit.models.PPPNet
in_size: ${model_size.in_size}      # ROI side S
out_size: ${model_size.out_size}    # side s of the dense maps and of Patch-PnP's input
image_channels: 3                   # 3 RGB, 1 mono
coord_channels: 2                   # 2D coordinate map channels fed to Patch-PnP
priors:                             # pppkit.polar.PolarPriors (+model.priors.angles=[...] for a mirrored sensor)
  _target_: pppkit.polar.PolarPriors
  projection: perspective           # perspective (each pixel's ray) | orthographic (the optical axis)
  per_channel: false                # AOLP/DOLP per colour channel: needs the polar fusion's polar_channels = image_channels
  transmitted: true                 # transparent objects (interfaces > 1 in their facts: the bottle) get the transmitted model
branches:                           # name -> input block + encoder, in the decoder's order; null drops one
  polar:
    fusion: {_target_: pppkit.models.PolarFusion, _partial_: true, image_channels: "${model.image_channels}", polar_channels: 1,
             branch_channels: 16, out_channels: 16}
    encoder: {_target_: pppkit.models.ResNetEncoder, _partial_: true, depth: "${model_size.encoder_depth}",
              width: "${model_size.encoder_width}"}
  physical:
    fusion: {_target_: pppkit.models.PriorFusion, _partial_: true, branch_channels: 16, out_channels: 16}
    encoder: {_target_: pppkit.models.ResNetEncoder, _partial_: true, depth: "${model_size.encoder_depth}",
              width: "${model_size.encoder_width}"}
decoder:                            # called with the encoders' channels, in_size and out_size
  _target_: pppkit.models.SkipDecoder
  _partial_: true
  width: ${model_size.decoder_width}
heads:                              # called with the decoder's width
  _target_: pppkit.models.GeometryHeads
  _partial_: true
  normals: true
pnp:                                # Patch-PnP, called with its input channels and size; null = no learned head
  _target_: pppkit.pnp.PatchPnP
  _partial_: true
  hidden: ${model_size.pnp.hidden}
  fc_dims: ${model_size.pnp.fc_dims}
  num_groups: ${model_size.pnp.num_groups}
mask_attention: none   # none (paper) | mul (NOCS, normals x predicted mask) | concat (mask as a Patch-PnP channel)
pnp_grad: 1.0          # gradient factor from Patch-PnP's input into the dense maps (1 = end to end, paper; 0 = detached)
encoder_weights: null  # torchvision ResNet-18/34 state_dict file (ImageNet) for every encoder; null = random init
channels_last: true    # NHWC weights/activations: no NCHW<->blocked reorders around each CPU convolution (same values)
