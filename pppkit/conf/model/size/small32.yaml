# @package model
# The small CPU size with 32x32 maps: ResNet-18 encoders, 64x64 ROI in, 32x32 maps out, decoder
# width 64. Four times the output cells of `small` (thin parts such as tines and blades get cells
# of their own, and RANSAC-PnP correspondences) for about 1.3x its training step; 128 -> 32
# costs about 3.5x (docs/study.md).
encoder_depth: 18
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 64
in_size: 64
out_size: 32
patch_pnp:
  hidden: 64
  fc_dims: [256, 128]
  num_groups: 16
