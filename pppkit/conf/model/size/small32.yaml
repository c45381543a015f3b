# @package model_size
# The small CPU size with 32x32 maps: ResNet-18 encoders, 64x64 ROI in, 32x32 maps out, decoder
# width 64. Four times the output cells of `small` (thin parts such as tines and blades get cells
# of their own, and RANSAC-PnP correspondences). A training step at the demo's width costs 1.7x
# the FLOPs of `small` (1.87 against 1.12 GFLOPs per sample; 1.4-1.8x the time on a loaded 2-core
# CPU); ROI 128 -> 32 would cost 4.0x (1.8-2.9x the time), 96 -> 32 is no power-of-two ratio.
encoder_depth: 18
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 64
in_size: 64
out_size: 32
pnp:                        # Patch-PnP's width
  hidden: 64
  fc_dims: [256, 128]
  num_groups: 16
