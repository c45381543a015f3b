# PPP-Net, full model (polarised images + AOLP/DOLP encoder, physical-priors encoder, dual fusion).
# Size defaults to the paper's (ResNet-34, ROI 256 -> 64, decoder width 256); pick
# `model/size=cpu` for the reduced CPU configuration or `model/size=tiny` for tests.
defaults:
  - _self_
  - size: paper

variant: full          # full | rgb | polar_rgb | polar_rgb_normals  (paper Table 1)
fusion: dual           # dual (two encoders, authors' design) | concat (one encoder, Deep-SfP style)
coord_channels: 2      # 2D coordinate map channels fed to Patch-PnP
mask_attention: none   # none (paper) | mul (NOCS, normals x predicted mask) | concat (mask as a Patch-PnP channel)
pnp_grad: 1.0          # gradient factor from Patch-PnP's input into the dense maps (1 = end to end, paper; 0 = detached)
patch_pnp: null        # extra PatchPnP kwargs (hidden, num_convs, fc_dims, norm, ...); null = defaults
priors: null           # PolarPriors kwargs, e.g. {angles: [...]} for a mirrored sensor, {per_channel: true},
                       # {projection: orthographic} (zenith from the optical axis instead of each pixel's ray)
encoder_weights: null  # torchvision ResNet-18/34 state_dict file (ImageNet) for both encoders; null = random init
channels_last: true    # NHWC weights/activations: no NCHW<->blocked reorders around each CPU convolution (same values)
