# @package model_size
# Paper size: ResNet-34 encoders, 256x256 ROI in, 64x64 maps out, decoder width 256 (GPU).
encoder_depth: 34
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 256
in_size: 256
out_size: 64
pnp:                        # Patch-PnP's width: PatchPnP's defaults
  hidden: 128
  fc_dims: [1024, 256]
  num_groups: 32
