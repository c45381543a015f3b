# @package model_size
# Tiny size for tests and smoke runs: ResNet-18, 64x64 ROI in, 16x16 maps out, decoder width 32.
encoder_depth: 18
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 32
in_size: 64
out_size: 16
pnp:                        # Patch-PnP's width
  hidden: 32
  fc_dims: [64, 32]
  num_groups: 8
