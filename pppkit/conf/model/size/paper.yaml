# @package model
# Paper size: ResNet-34 encoders, 256x256 ROI in, 64x64 maps out, decoder width 256 (GPU).
encoder_depth: 34
encoder_width: 64           # channels of the first stage (64 = torchvision ResNet; later stages double it)
decoder_width: 256
in_size: 256
out_size: 64
