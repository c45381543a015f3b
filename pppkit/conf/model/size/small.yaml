# @package model_size
# Small CPU size for the few-minute demo: ResNet-18 encoders, 64x64 ROI in, 16x16 maps out,
# decoder width 64 (about 1/4 of the `cpu` size's compute; with the half-resolution demo camera a
# 64x64 ROI is close to the objects' native pixel size).
encoder_depth: 18
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 64
in_size: 64
out_size: 16
pnp:                        # Patch-PnP's width
  hidden: 64
  fc_dims: [256, 128]
  num_groups: 16
