# @package model_size
# Reduced CPU size: ResNet-18 encoders, 128x128 ROI in, 32x32 maps out, decoder width 128
# (about 1/8 of the paper-size compute; used by the demo and CPU experiments).
encoder_depth: 18
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 128
in_size: 128
out_size: 32
pnp:                        # Patch-PnP's width: PatchPnP's defaults
  hidden: 128
  fc_dims: [1024, 256]
  num_groups: 32
